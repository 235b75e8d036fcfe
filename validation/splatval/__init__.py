"""splat validation helpers: readers for splat output, deposit metrics shared by
splat and LAMMPS, LAMMPS granular and MACHDYN drivers, and the report."""
