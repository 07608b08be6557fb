# A planar two-link arm in the horizontal plane (no gravity) under computed torque: uniform
# links of length 0.5 m and mass 1 kg, joint angles q1 (shoulder) and q2 (elbow, relative),
# RK4 steps of eta. The inputs are the joint accelerations v that the computed-torque law
# tau = M^(v) + c^ asks for; an LQR about the goal adds its part to them (the MPC's input is
# added to the LQR's). The controller's model is not the arm: it takes the second link's
# mass as 0.95 kg (the arm's is 1 kg, dm = 0.05 kg). M(q) and the Coriolis terms c(q, w) are
# linear in that mass, M = M^ + dm D(q) and c = c^ + dm c~(q, w), so the arm's
# M q'' + c = tau gives
#     q'' = v - dm M(q)^-1 (D(q) v + c~(q, w)),
# written below in that form (a model error times a bounded term, which the certificate can
# enclose; M^-1 (M^ v + c^ - c) literally would not cancel in interval arithmetic). With
# dm = 0 the joints are two double integrators. The end effector (the declared body) is
# what must avoid obstacles (conf/scenario/two_link_arm_reach.yaml).
name: two_link_arm
T: 100
x0: [-0.2, 1.6, 0.0, 0.0]
states: [q1, q2, w1, w2]
inputs: [v1, v2]
params:
  l1: 0.5
  l2: 0.5
  m1: 1.0
  m2: 1.0
  dm: 0.05
eta: 0.05
integrator: rk4
u_max: 1.0
goal: [0.3, 1.2, 0.0, 0.0]
definitions:
  lc1: l1 / 2.0
  lc2: l2 / 2.0
  i1: m1 * l1**2 / 12.0
  # d(M)/d(m2), the part of the inertia the second link's mass scales
  d11: l2**2 / 12.0 + l1**2 + lc2**2 + 2.0 * l1 * lc2 * cos(q2)
  d12: l2**2 / 12.0 + lc2**2 + l1 * lc2 * cos(q2)
  d22: l2**2 / 12.0 + lc2**2
  m11: i1 + m1 * lc1**2 + m2 * d11
  m12: m2 * d12
  m22: m2 * d22
  det: m11 * m22 - m12**2
  # D v + c~, c~ = d(c)/d(m2): the Coriolis and centrifugal terms per kg of the second link
  s1: d11 * v1 + d12 * v2 - l1 * lc2 * sin(q2) * (2.0 * w1 * w2 + w2**2)
  s2: d12 * v1 + d22 * v2 + l1 * lc2 * sin(q2) * w1**2
rate:
  q1: w1
  q2: w2
  w1: v1 - dm * (m22 * s1 - m12 * s2) / det
  w2: v2 - dm * (m11 * s2 - m12 * s1) / det
body: [l1 * cos(q1) + l2 * cos(q1 + q2), l1 * sin(q1) + l2 * sin(q1 + q2)]
stabiliser: {kind: lqr, q: [10.0, 10.0, 10.0, 10.0], r: [1.0, 1.0]}
lipschitz: certified
noise_variance:
  literal: 1.0e-8
  eta_squared: 1.0e-8
# the joint angles and rates the reach needs, from x0 to the goal with room around them (q1
# is freed by the certificate: nothing depends on it)
lipschitz_region:
  low: [-0.5, 0.9, -0.5, -0.5]
  high: [0.5, 1.8, 0.5, 0.5]
