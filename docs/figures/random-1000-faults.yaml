# The fault plan of the README's large-swarm figures (docs/figures/random-1000-*.png):
# agents 1 to 20 hear nobody for t in [1, 1.5), agent 424 crashes at t = 2.5 and agent 100 at t = 3.
links:
  - {from: "*", to: ["1", "2", "3", "4", "5", "6", "7", "8", "9", "10", "11", "12", "13", "14", "15", "16", "17", "18", "19", "20"], drop: 1.0, window: [1.0, 1.5]}
agents:
  - {agent: "424", crash: 2.5}
  - {agent: "100", crash: 3.0}
