# Every setting of a bake, at its default. Copy and edit, then:
#   baker bake scene.glb -o out/ --config my.yaml [--set key=value ...]
scene:
  up_axis: y            # the file's up axis: y (glTF) or z
  scale: 1.0            # metres per file unit
shading:
  method: horizon       # horizon | embree (rays) | hybrid (search, rays for covered texels) | auto
atlas:
  unwrap: xatlas        # xatlas | keep (the glTF's own TEXCOORD_1)
  texels_per_unit: 2.0  # lightmap texels per metre
  max_page_size: 2048   # largest atlas page side; bigger scenes get more pages
  padding: 2            # texels between charts (>= 2)
  max_memory_mb: 8192   # bake refused up front if its atlas pages would need more
horizon:
  directions: 32        # azimuths searched per texel (1..1024)
  search: hierarchical  # hierarchical | brute (identical results; brute is the reference)
  cell_size: null       # height-buffer cell in metres; null = one lightmap texel
  max_buffer_mb: 512    # memory bound of the height buffer; cells grow to fit it
  max_gaps: 4           # open gaps kept per buffer column (under crowns, eaves); 0 = solid columns
  min_gap: null         # gaps thinner than this (metres) are filled; null = half a cell
  near_field: null      # metres within which cells are answered from their triangles; null = 80 cells
rays:                   # the Embree bake (method embree, covered texels of hybrid)
  samples: 256          # stratified rays per texel
  max_distance: null    # ray length in metres; null = sky visibility, a number = ambient occlusion
  seed: 0               # seed of the directions: the same seed gives the same bake bit for bit
sky:
  weighting: cosine     # cosine (irradiance, open ground = 1) | solid_angle (sky view factor)
  sky_color: [1.0, 1.0, 1.0]  # linear RGB of the uniform sky
output:
  exr_dtype: half       # half | float
  stitch_seams: true    # make both sides of smooth chart seams agree in the pages
  preview: false        # also write <stem>.preview.png and <stem>.atlas.png
estimate:               # the error estimate of horizon and hybrid bakes, against rays
  texels: 2000          # texels traced (0: no estimate)
  estimate_samples: 512 # rays per traced texel, in two independent halves
  estimate_seed: 0      # seed of the texel sample and its rays
quality:
  target_rmse: 0.02     # method auto: the cheapest settings whose estimated RMSE is below this
