"""Sensor components: object generators that turn raw sensor data into detected objects."""
