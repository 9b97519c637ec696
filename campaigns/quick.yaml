# A quick campaign (about two minutes on 2 cores): both shipped families at their defaults,
# 8 missions each, the thesis's method against a cost-based dispatcher and a greedy allocator.
#   bnmrta evaluate campaigns/quick.yaml --out results/quick
name: quick
seed: 0
missions: 8
families:
  - family: search_rescue      # Chapter 9: 6 robots, 3 sites (detect, deliver), gather
  - family: warehouse          # 6 robots, 6 orders arriving, 2 inventory scans
policies:
  - {allocation: exact, rates: networks, tables: expert}   # the thesis's method
  - {allocation: exact, rates: cost}                       # cost-based dispatcher
  - {allocation: greedy, rates: networks, tables: expert}
