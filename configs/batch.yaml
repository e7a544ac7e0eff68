# A nightly bake of the shared scenes: delft.glb and TestScene.gltf, and the village's
# houses and tree, each into its own folder; a job whose files and settings are unchanged
# since its last bake is skipped (out/batch/manifest.json says what ran).
#   baker batch configs/batch.yaml [--jobs 2] [--dry-run] [--force]
# Paths are relative to this file.
defaults:
  atlas: {texels_per_unit: 1}
jobs:
  - input: ../tests/data/*.gl*            # delft.glb, TestScene.gltf
    output: ../out/batch/{stem}/
  - input: ../tests/data/village/*.glb
    output: ../out/batch/village/{stem}/
