# hmpc's built-in dance: both parts, one second apart (written by make_dance.py)
name: dance
parts:
- part1.yaml
- part2.yaml
gap: 1.0
