"""The scenario config file's shared part: the tables every process reads (world, scenario, docking, vehicles)
and the loader rules (``extends`` chains merged key by key, unknown keys are errors, every error names
``<file>: <dotted.key>``). ``offboard/`` and ``sitl/`` may not import each other; both build their own config
model from these pieces (``offboard/config.py``, ``sitl/config.py``), so the file has one schema.
"""
