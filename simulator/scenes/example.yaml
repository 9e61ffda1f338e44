# Example scene: a 40 degree planar slope (200 m horizontal) over a 150 m flat runout,
# a trail crossing the slope foot, a fence on the runout. Run it with
#   python -m simulator run simulator/scenes/example.yaml --out out/example
name: example
terrain:
  synthetic:
    kind: profile
    crs: EPSG:2056
    cell_size: 1.0          # m
    width: 100.0            # m
    origin: [2600000.0, 1200100.0]
    segments:
      - {length: 200.0, slope_deg: 40.0}
      - {length: 150.0, slope_deg: 0.0}
releases:
  area:
    polygon: [[2600003.0, 1200030.0], [2600010.0, 1200030.0],
              [2600010.0, 1200070.0], [2600003.0, 1200070.0]]
    n_points: 40
    seed: 1
  volumes: [1.0, 0.5]       # m3, released together
  height: 1.0               # m above ground
  velocity: [1.0, 0.0, 0.0] # m/s
  jitter: 0.5               # m
  speed_jitter: 0.2         # m/s
  spin_jitter: 0.2          # rad/s
params:
  dt: 0.01
  stop_speed: 0.5
  min_fragment_volume: 0.001
  default_material:
    break_ratio: 0.35
control_lines:
  - name: trail
    coords: [[2600205.0, 1200000.5], [2600205.0, 1200099.5]]
  - name: road
    coords: [[2600260.0, 1200000.5], [2600260.0, 1200099.5]]
fences:
  - coords: [[2600230.0, 1200010.0], [2600230.0, 1200090.0]]
    height: 3.0             # m
    capacity_kj: 500.0      # kJ
    enabled: true
run:
  n_releases: 2000
  seed: 42
  fragmentation: true
  keep_trajectories: 20
