# Foj quarry real-scale test (Vallirana; thesis 3.2, Matas et al. 2020 sections 3-5), rebuilt
# as a profile: a 42.4 degree rock plane 19 m high over a nearly flat platform, DEM 0.2 m.
# One event = one release of the 21 tested blocks (0.5-2.25 m3, spread evenly), each dropped
# 9 m above the plane (field: 8-10 m) with 0.2 m/s horizontal velocity from one seeder.
# Calibrated parameters of the article's section 5; the breakage threshold is ours (see
# `python -m simulator foj-report` and docs/adr/0003-fragmentation-reading.md).
name: foj
terrain:
  synthetic:
    kind: profile
    crs: EPSG:25831          # ETRS89 / UTM 31N (metres)
    cell_size: 0.2           # m
    width: 40.0              # m
    origin: [0.0, 40.0]
    segments:
      - {length: 10.0, slope_deg: 0.0}     # crest
      - {drop: 19.0, slope_deg: 42.4}      # the rock plane
      - {length: 70.0, slope_deg: 1.0}     # the platform
releases:
  # the plane is 9 m below this point: x = 10 + (crest - 6 m)/tan(42.4)
  points: [[16.5665, 20.0]]
  volumes: [0.5, 0.5875, 0.675, 0.7625, 0.85, 0.9375, 1.025, 1.1125, 1.2, 1.2875, 1.375,
            1.4625, 1.55, 1.6375, 1.725, 1.8125, 1.9, 1.9875, 2.075, 2.1625, 2.25]
  height: 9.0
  velocity: [0.2, 0.0, 0.0]
  spin: [0.0, 0.0, 0.0]
  jitter: 0.0
  speed_jitter: 0.0
  spin_jitter: 0.0
params:
  tracking: full                  # the validation flies every fragment (docs/adr/0010)
  dt: 0.01
  stop_speed: 0.5
  contact_tolerance: 0.01
  min_fragment_volume: 8.0e-6     # the smallest fragment measured (2 x 2 x 2 cm)
  density: 2650.0
  default_material:
    kna: 19.54
    knb: -1.03
    et05: 22.6
    a1: 0.0031
    a2: 0.7562
    b1: -1.6125
    b2: 2.4875
    q1: -0.5125
    q2: 1.0
    cone_deg: 83.0
    # not given by the article (ours): roughness of the quarry surfaces, rad
    slope_var: 0.5
    aspect_var: 0.1
    break_ratio: 0.3
    rolling_friction: 0.0         # the article's model: no rolling resistance (ADR 0009)
run:
  n_releases: 100
  seed: 2020
  fragmentation: true
