# Noise of eqs. 4-6 and the first guess of eq. 7 (docs/setup.md). State order:
# [theta1, theta2, omega1, omega2]. The velocities are not measured: estimating them is the point.
H:
  value: [[1, 0, 0, 0], [0, 1, 0, 0]]
  unit: "1"
  source: "assumed: joint encoders measure the two angles (paper eq. 5 leaves H open)"
R:
  value: [[2.5e-5, 0], [0, 2.5e-5]]
  unit: rad^2
  source: "assumed, physical (the calibration keeps it): angle sensor noise sigma = 0.005 rad = 0.29 deg, one step of a 10-bit reading of a potentiometer over 300 deg (300 deg / 1024 = 0.0051 rad), the joint sensor of a small hobby arm"
Q:
  value: [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 1.0e-6, 0], [0, 0, 0, 1.0e-6]]
  unit: "rad^2 (angles), (rad/s)^2 (velocities), per step"
  source: "assumed, physical (the calibration keeps it): sigma = 0.001 rad/s per step on the velocities (an unmodelled angular acceleration, friction or torque ripple, of 0.1 rad/s^2 sd over each 0.01 s step, a quarter of the free arm's own initial shoulder deceleration, 0.43 rad/s^2), none on the angles (they integrate the velocities)"
guess_sigma:
  value: [0.05, 0.05, 1.0, 1.0]
  unit: "rad, rad, rad/s, rad/s"
  source: "assumed: first-guess spread around the first measurement and zero velocity (eq. 7)"
