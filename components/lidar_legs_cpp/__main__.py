"""`python -m components.lidar_legs_cpp etc/lidar_legs.toml`: runs the LIDAR leg/person component."""

from components.lidar_legs_cpp.component import LidarLegs

if __name__ == "__main__":
    raise SystemExit(LidarLegs.main())
