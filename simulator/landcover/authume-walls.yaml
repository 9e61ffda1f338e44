# Authume quarry zones raster (authume_zones_0p5m.tif) with its hard-ground class split by the
# DEM's slope (docs/adr/0022): the rock walls get a material of their own, the compacted floor
# and the bench keep the one of simulator/landcover/authume.yaml (the default mapping, which
# this file leaves unchanged). Chosen from the presets' descriptions and the DEM's geometry,
# before any run with it, not fitted to the runouts.
default: rockrisk-default
classes:
  # vegetated slope: soil under grass -> Rockyfor3D "fine soil material (depth < ~100 cm)"
  1: rockyfor3d-soil2
  # hard ground under 50 deg: the compacted quarry floor and the bench -> "bedrock with thin
  # weathered material or soil cover" (crushed limestone over bedrock), as authume.yaml
  2: rockyfor3d-soil5
  # rocky slope / scree -> "talus slope (diameter > ~10 cm)"
  3: rockyfor3d-soil4
  # hard ground steeper than 50 deg: the quarry's cut limestone walls, bare rock without a
  # weathered cover -> Rockyfor3D soil type 6 "Bedrock" (Rn 0.53, range 0.50-0.60; smooth:
  # Rg 0 / 0.02 / 0.05 m)
  4: rockyfor3d-soil6
slope_split:
  # The DEM renders the vertical walls as 1-2 cell ramps; their cells read 50-87 deg (central
  # differences over 1 m), the bench and the floor under 16 deg, the walls' rims and feet
  # 35-50 deg. The class-2 slope histogram has its trough at 45-50 deg (485 cells per 5 deg
  # against 917 at 40-45 and 558 at 50-55); 50 deg is also the wall threshold of the zones
  # (simulator/authume_zones.py). 2,565 of the 39,715 class-2 cells are steeper.
  2: {steeper_than_deg: 50, class: 4}
