"""RFID tag locator: the two-antenna RSSI model, the grid locator, calibration and the component.

Modules: `model` (forward model, imported by the simulator), `locator` (likelihood over a polar grid),
`worker` (validation, windows, identity, frames), `calibration` (`mmr rfid calibrate`), `sources`
(reader adapters), `component` (the Zenoh component), `settings` (the config's tables).
"""
