# The study behind docs/evaluation.md, first half: every policy on the same 60 missions of the
# uncertain world (common random numbers), the networks with the expert tables. (The thesis's
# GA runs inside missions too, `allocation: ga`, but at 200 generations per MRTA process it
# costs ~5 s of CPU a mission; it is left out here to keep the study within ~15 minutes.)
#   bnmrta evaluate campaigns/thesis.yaml --out results/thesis
#   bnmrta train results/thesis/attempts.parquet --augment facts --out campaigns/thesis-learned.yaml
#   bnmrta evaluate campaigns/thesis-after.yaml --out results/thesis-after
name: thesis
seed: 0
missions: 30
max_processes: 60      # a run past 60 MRTA processes (a mission takes ~10) is a livelock: stopped, failed
families:
  - family: search_rescue
  - family: warehouse
policies:
  - {allocation: exact, rates: networks, tables: expert}   # the thesis's method
  - {allocation: exact, rates: cost}                       # cost-based dispatcher
  - {allocation: exact, rates: random}                     # the solver without information
  - {allocation: greedy, rates: networks, tables: expert}
  - {allocation: auction, rates: networks, tables: expert}
