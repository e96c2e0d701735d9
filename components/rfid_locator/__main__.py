"""`python -m components.rfid_locator etc/rfid_locator.toml`: runs the RFID locator component."""

from components.rfid_locator.component import RfidLocator

if __name__ == "__main__":
    raise SystemExit(RfidLocator.main())
