# Leader-follower example of the paper, section 6.2 (network G1', Figure 5): the weights of G1,
# inputs w1 = w2 = [0.2, 0.4, 0.6] with B_11 = A_25 (into agent 1) and B_52 = A_12 (into agent 5).
# As in paper-g1, A_12 is stored symmetric with 1.64 (the paper prints 1.641 for one entry).
name: paper-g1-leader
dimension: 3
agents: ["1", "2", "3", "4", "5"]
edges:
  - {between: ["1", "2"], weight: [[10.14, 1.64, -2.16], [1.64, 10.06, -1.58], [-2.16, -1.58, 12.45]]}
  - {between: ["2", "3"], weight: [[-9.75, 1.87, 4.69], [1.87, -7.17, 0.72], [4.69, 0.72, -9.51]]}
  - {between: ["1", "5"], weight: [[12.42, -1.51, -1.07], [-1.51, 11.52, -1.1], [-1.07, -1.1, 14.4]]}
  - {between: ["2", "5"], weight: [[3.03, -2.21, 3.92], [-2.21, 4.58, -1.63], [3.92, -1.63, 5.6]]}
  - {between: ["3", "4"], weight: [[7.36, 4.67, 5.13], [4.67, 10.89, -2.31], [5.13, -2.31, 9.92]]}
  - {between: ["4", "5"], weight: [[-4.88, -3.07, 0.46], [-3.07, -2.82, -2.03], [0.46, -2.03, -6.13]]}
inputs:
  w1: [0.2, 0.4, 0.6]
  w2: [0.2, 0.4, 0.6]
input_edges:
  - {agent: "1", input: w1, weight: [[3.03, -2.21, 3.92], [-2.21, 4.58, -1.63], [3.92, -1.63, 5.6]]}
  - {agent: "5", input: w2, weight: [[10.14, 1.64, -2.16], [1.64, 10.06, -1.58], [-2.16, -1.58, 12.45]]}
protocol: {saturation: 0.5, rho: 0.9, delta: 1.0, beta: 1.0, theta: 1.0, psi0: 0.5}
horizon: 6.0
