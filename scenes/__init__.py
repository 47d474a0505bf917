"""Scene files shipped with fapa (terrain blocks and candidate plans), one TOML file each."""
