# Presets and overrides: delft.glb at the production preset and as a draft for review,
# and the village's houses with a preset of this file's own and two overrides.
#   baker batch configs/batch_presets.yaml
# A job's settings are the defaults, then its presets in order, then its `set`; presets
# are this file's `presets` and configs/presets/ (draft, preview, production).
defaults:
  atlas: {texels_per_unit: 1}
presets:
  houses:
    horizon: {directions: 24}
    output: {preview: true}
jobs:
  - name: delft-production
    input: ../tests/data/delft.glb
    output: ../out/presets/production/
    preset: production
  - name: delft-draft
    input: ../tests/data/delft.glb
    output: ../out/presets/draft/
    preset: draft
  - input: ../tests/data/village/house*.glb
    output: ../out/presets/houses/{stem}/
    preset: [houses]
    set: {method: hybrid, samples: 64}
