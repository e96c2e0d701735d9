"""`python -m mpi etc/mpi.toml`: runs the MPI component (see mpi.component)."""

from mpi.component import Mpi

if __name__ == "__main__":
    raise SystemExit(Mpi.main())
