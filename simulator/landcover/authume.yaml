# Land-cover mapping of the Authume quarry zones raster (authume_zones_0p5m.tif) onto the
# material library (simulator/materials.py, docs/materials.md): class code -> preset name,
# optionally {material: name, overrides: {field: value}}. Chosen from the zones' descriptions,
# before any run on the data, and not fitted to it (docs/adr/0009):
default: rockrisk-default
classes:
  # vegetated slope: soil under grass -> Rockyfor3D "fine soil material (depth < ~100 cm)"
  1: rockyfor3d-soil2
  # hard ground: rock wall and compacted quarry floor -> "bedrock with thin weathered material
  # or soil cover" (the floor, where the blocks stop, is crushed limestone over bedrock)
  2: rockyfor3d-soil5
  # rocky slope / scree -> "talus slope (diameter > ~10 cm)"
  3: rockyfor3d-soil4
