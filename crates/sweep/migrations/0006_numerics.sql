-- The numerics revision a finished job was computed with (`farm::NUMERICS_REVISION`):
-- results are bit-identical only within one revision. Jobs finished before this column
-- existed were computed by revision 1 (the gemm crate's CPU-chosen kernels and the
-- platform's libm: their bits depend on the CPU family that made them); NULL means that.
ALTER TABLE jobs ADD COLUMN numerics INTEGER;
