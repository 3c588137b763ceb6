"""Catenary model core: line definitions, ANCF wires, droppers, form-finding and statics.

numpy and scipy only; nothing here knows FMI (the FMU slave module is a thin adapter).
"""
