"""What the compiled core is: which of the built variants this process
loaded (:mod:`adaptmpc._variants` chooses one per CPU), the instruction sets
it was compiled for and those the CPU has, the compiler and Eigen. The
benchmarks print it beside their figures, since the core's speed depends on
it more than on anything else.
"""

from __future__ import annotations

from dataclasses import dataclass

from adaptmpc import _core, _cpu


@dataclass(frozen=True)
class BuildInfo:
    """The loaded core and the CPU it runs on.

    Attributes:
        variant: the loaded variant ("native", "x86_64", "x86_64_v3",
            "x86_64_v4" or "generic").
        variants: every variant this install holds.
        target_flags: the compiler's target flags for the loaded variant.
        target_features: the x86 instruction sets those flags let the
            compiler use (and so the CPU must have); empty elsewhere.
        cpu_features: those of the same sets that this CPU supports.
        compiler: the compiler and its version.
        eigen: Eigen's version.
        eigen_simd: the SIMD instruction sets Eigen's own kernels use.
        vector_lanes: the width, in doubles, of the core's own kernels'
            vectors (2: SSE2 or NEON, 4: AVX2, 8: AVX-512).
        product_block: the register block of the core's products (rows,
            columns).
    """

    variant: str
    variants: tuple[str, ...]
    target_flags: str
    target_features: tuple[str, ...]
    cpu_features: tuple[str, ...]
    compiler: str
    eigen: str
    eigen_simd: str
    vector_lanes: int
    product_block: tuple[int, int]

    def summary(self) -> str:
        """One line: the variant, its flags and what it uses."""
        flags = self.target_flags or "the compiler's defaults"
        return (f"core variant {self.variant} ({flags}; {self.vector_lanes}-double vectors, Eigen {self.eigen} "
                f"with {self.eigen_simd}; {self.compiler}); built: {', '.join(self.variants)}")


def build_info() -> BuildInfo:
    """The :class:`BuildInfo` of the core this process loaded."""
    raw = _core.build_info()
    block, lanes = raw["product_block"], raw["vector_lanes"]
    assert isinstance(block, tuple) and isinstance(lanes, int)
    return BuildInfo(
        variant=str(raw["variant"]),
        variants=tuple(sorted(_cpu.variants)),
        target_flags=str(raw["target_flags"]),
        target_features=tuple(f for f in str(raw["target_features"]).split(",") if f),
        cpu_features=tuple(_cpu.features()),
        compiler=str(raw["compiler"]),
        eigen=str(raw["eigen"]),
        eigen_simd=str(raw["eigen_simd"]),
        vector_lanes=lanes,
        product_block=(int(block[0]), int(block[1])),
    )


__all__ = ["BuildInfo", "build_info"]
