# Finer lightmap and buffer, more directions: slower, smaller error near walls.
atlas:
  texels_per_unit: 4.0
horizon:
  directions: 64
  cell_size: 0.125
