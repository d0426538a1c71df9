// A vector of the target's width, for the dense kernels (dense.cpp). Every
// kernel is written once for "kLanes doubles" and the compiler lowers the
// arithmetic to the target's own instructions: 8 lanes with AVX-512, 4 with
// AVX (AVX2, FMA), 2 with SSE2 (every x86-64) and NEON (every aarch64). A
// vector wider than the target's registers would be split by the compiler
// and spilled to the stack, which made the kernels slower than Eigen on AVX2.
// ADAPTMPC_VECTOR_LANES forces a width (the kernel tests build every width
// on any CPU; a width the target lacks is correct but slow).
#pragma once

namespace adaptmpc::simd {

// The target's own width in doubles.
#if defined(__AVX512F__)
#define ADAPTMPC_TARGET_LANES 8
#elif defined(__AVX__)
#define ADAPTMPC_TARGET_LANES 4
#else
#define ADAPTMPC_TARGET_LANES 2
#endif

#if defined(ADAPTMPC_VECTOR_LANES)
inline constexpr int kLanes = ADAPTMPC_VECTOR_LANES;
#else
inline constexpr int kLanes = ADAPTMPC_TARGET_LANES;
#endif
static_assert(kLanes == 2 || kLanes == 4 || kLanes == 8, "ADAPTMPC_VECTOR_LANES must be 2, 4 or 8");

// The vector registers the compiler may use: 32 on AVX-512 and aarch64, 16
// on SSE2 and AVX2.
#if defined(__AVX512F__) || defined(__aarch64__)
inline constexpr int kRegisters = 32;
#else
inline constexpr int kRegisters = 16;
#endif

// Register blocks of the kernels, in vectors. small_product keeps
// kProductRowVectors x kProductColumns accumulators, kProductRowVectors
// loaded rows of A and one broadcast of B in registers: 3 x 4 (12 + 3 + 1)
// fills AVX2's 16, 4 x 2 leaves SSE2 room for its separate multiply and add
// (no FMA), and the 32-register targets keep 4 x 2 (AVX-512, as measured on
// its development machine) or 4 x 4 (NEON's 2 lanes). subtract_chain keeps
// 2 x kChainVectors accumulators (two chains per entry).
#if defined(ADAPTMPC_PRODUCT_BLOCK_ROWS) && defined(ADAPTMPC_PRODUCT_BLOCK_COLUMNS)
inline constexpr int kProductRowVectors = ADAPTMPC_PRODUCT_BLOCK_ROWS;
inline constexpr int kProductColumns = ADAPTMPC_PRODUCT_BLOCK_COLUMNS;
#else
inline constexpr int kProductRowVectors = kLanes == 4 ? 3 : 4;
inline constexpr int kProductColumns = kLanes == 4 ? 4 : (kLanes == 2 && kRegisters == 32 ? 4 : 2);
#endif
inline constexpr int kChainVectors = 4;

// The reduced alignment makes dereferencing an unaligned pointer to it well
// defined, and may_alias lets it read and write the doubles of Eigen's
// storage without breaking strict aliasing.
typedef double V __attribute__((vector_size(8 * kLanes), aligned(8), may_alias));

inline V load(const double* p) { return *reinterpret_cast<const V*>(p); }

// A vector loaded once and kept in a register: without this hint GCC folds
// the load into every multiply-add that uses it (x86's memory operands), so a
// block reads each row of A once per column instead of once, and the
// kernels become bound by loads instead of arithmetic. Costs nothing.
inline V load_kept(const double* p) {
  V v = load(p);
#if !defined(ADAPTMPC_VECTOR_LANES) || ADAPTMPC_VECTOR_LANES <= ADAPTMPC_TARGET_LANES  // fits one register
#if defined(__x86_64__) || defined(__i386__)
  asm("" : "+v"(v));
#elif defined(__aarch64__)
  asm("" : "+w"(v));
#endif
#endif
  return v;
}
inline void store(double* p, const V& v) { *reinterpret_cast<V*>(p) = v; }

}  // namespace adaptmpc::simd
