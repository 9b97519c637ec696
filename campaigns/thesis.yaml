# The study behind docs/evaluation.md, first half: every policy on the same 80 missions of the
# uncertain world (common random numbers), the networks with the expert tables.
#   bnmrta evaluate campaigns/thesis.yaml --out results/thesis
#   bnmrta train results/thesis/attempts.parquet --out campaigns/thesis-learned.yaml
#   bnmrta evaluate campaigns/thesis-after.yaml --out results/thesis-after
name: thesis
seed: 0
missions: 40
families:
  - family: search_rescue
  - family: warehouse
policies:
  - {allocation: exact, rates: networks, tables: expert}   # the thesis's method
  - {allocation: exact, rates: cost}                       # cost-based dispatcher
  - {allocation: exact, rates: random}                     # the solver without information
  - {allocation: greedy, rates: networks, tables: expert}
  - {allocation: auction, rates: networks, tables: expert}
  - {allocation: ga, rates: networks, tables: expert}      # the thesis's GA, inside missions
