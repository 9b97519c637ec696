# The study's second half: fresh missions (seeds 1000-1029), the expert tables against the
# tables learned from the first half's attempts (campaigns/thesis-learned.yaml, written by
#   bnmrta train results/thesis/attempts.parquet --augment facts --out campaigns/thesis-learned.yaml).
#   bnmrta evaluate campaigns/thesis-after.yaml --out results/thesis-after
name: thesis-after
seed: 1000
missions: 30
max_processes: 60
families:
  - family: search_rescue
  - family: warehouse
policies:
  - {allocation: exact, rates: networks, tables: expert}
  - {allocation: exact, rates: networks, tables: thesis-learned.yaml}
  - {allocation: exact, rates: cost}
