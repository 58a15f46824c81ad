# Time grid and the two scenarios (docs/setup.md). The paper gives no time step, horizon
# or initial state.
dt:       {value: 0.01, unit: s, source: "assumed: 100 Hz encoders, RK4 step"}
duration: {value: 10.0, unit: s, source: "assumed: 1000 steps"}
free:
  theta0: {value: [0.7853981633974483, 1.5707963267948966], unit: rad, source: "assumed: shoulder 45 deg, elbow 90 deg, the usual start of planar reaching studies"}
  omega0: {value: [1.0, -1.0], unit: rad/s, source: "assumed: the free arm (paper eq. 2, tau = 0) released with this velocity"}
reach:
  theta0:    {value: [0.7853981633974483, 1.5707963267948966], unit: rad, source: "assumed: same start posture as free"}
  targets:   {value: [[0.15, 0.0], [0.0, -0.15], [-0.15, 0.0], [0.0, 0.15]], unit: m, source: "assumed: hand displacements of out-and-back reaches, 15 cm right, down, left, up"}
  move_time: {value: 0.7, unit: s, source: "assumed: minimum-jerk movement time (Flash & Hogan 1985), within 0.5-1 s"}
  hold_time: {value: 0.3, unit: s, source: "assumed: rest between movements"}
