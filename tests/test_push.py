import numpy as np
import pytest

from fapa.errors import InputError
from fapa.sim.push import acceleration_at, make_push, parse_push


def test_a_push_spec_is_parsed_with_a_normalised_direction_and_default_duration():
    p = parse_push("4.5:15.6:-2,-1,0")
    assert p.t == 4.5 and p.magnitude == 15.6 and p.duration == 0.01
    np.testing.assert_allclose(p.direction, np.array([-2, -1, 0]) / np.sqrt(5))
    assert parse_push("1:2:0,1,0:0.1").duration == 0.1


@pytest.mark.parametrize(
    "spec", ["1:2", "a:2:1,0,0", "1:2:1,0", "1:-2:1,0,0", "1:2:0,0,0", "1:2:1,0,0:0", "-1:2:1,0,0"]
)
def test_a_bad_push_spec_is_refused_and_the_message_shows_the_format(spec):
    with pytest.raises(InputError, match="T:A:DX,DY,DZ"):
        parse_push(spec)


def test_mean_acceleration_counts_only_the_overlap():
    p = make_push(1.0, 10.0, (1, 0, 0), 0.01)
    np.testing.assert_allclose(acceleration_at([p], 0.995, 1.005), [5.0, 0, 0])
    np.testing.assert_allclose(acceleration_at([p], 2.0, 2.01), [0, 0, 0])
