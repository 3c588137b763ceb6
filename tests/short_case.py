"""A short EN 50318 run (x = 55-125 m at 300 km/h, statistics over span 2, 1 m elements, about
1 s of wall time in-process) as a base scenario for the sweep and optimize tests."""

SHORT_BASE = """
[line]
preset = "en50318-2002"
[[pantograph]]
preset = "en50318-2002"
[run]
speed_km_h = 300.0
start_m = 55.0
end_m = 125.0
element_length_m = 1.0
[evaluation]
spans = [2, 2]
"""
