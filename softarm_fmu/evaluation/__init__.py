"""Judging runs: metrics, pictures, scene distributions, number formatting.

Owns: the metrics of a recording (:mod:`.metrics`: goals, clearances, stalls, Wilson
intervals), the pictures (:mod:`.plots`), the randomised scene distributions of the
bench (:mod:`.environments`), and the number formatter of tables (:mod:`.formatting`).

May import: the bottom layer, world and controller; never fmi or sim (it works on
recordings, whoever made them).
"""
