// The private extension module adaptmpc._cpu, compiled for the
// architecture's baseline so that it runs on any CPU of it: which
// instruction sets this CPU (and its operating system) supports, and which
// each built variant of the core needs, for adaptmpc._core to choose one
// before loading it (a variant whose instructions the CPU lacks would end
// the process at its first such instruction, not raise).
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <string>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <cpuid.h>
#endif

namespace py = pybind11;

namespace {

#if defined(__x86_64__) || defined(__i386__)

enum Register { EAX, EBX, ECX, EDX, AVX10 };
// The register state the operating system must have enabled (XCR0) for an
// instruction set, besides the CPU's support.
enum State { NONE, OSXSAVE, AVX, AVX512, AMX, APX };

struct Feature {
  const char* name;
  unsigned leaf, subleaf;
  Register reg;
  unsigned bit;
  State state;
};

constexpr Feature kFeatures[] = {
#define ADAPTMPC_X86_FEATURE(name, macro, leaf, subleaf, reg, bit, state) {name, leaf, subleaf, reg, bit, state},
#include "x86_features.hpp"
#undef ADAPTMPC_X86_FEATURE
};

struct Cpuid {
  unsigned r[4] = {0, 0, 0, 0};
  bool valid = false;
};

// CPUID of (leaf, subleaf), invalid where the CPU has no such leaf.
Cpuid cpuid(unsigned leaf, unsigned subleaf) {
  Cpuid out;
  const unsigned top = __get_cpuid_max(leaf & 0x80000000u, nullptr);
  if (top == 0 || leaf > top) return out;
  __cpuid_count(leaf, subleaf, out.r[0], out.r[1], out.r[2], out.r[3]);
  out.valid = true;
  return out;
}

// XCR0, the register state the operating system saves (0 without OSXSAVE).
unsigned long long xcr0(bool osxsave) {
  if (!osxsave) return 0;
  unsigned lo = 0, hi = 0;
  __asm__ volatile("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0));
  return (static_cast<unsigned long long>(hi) << 32) | lo;
}

bool state_enabled(State state, bool osxsave, unsigned long long xcr) {
  switch (state) {
    case NONE: return true;
    case OSXSAVE: return osxsave;
    case AVX: return (xcr & 0x6) == 0x6;                      // SSE and AVX (YMM) state
    case AVX512: return (xcr & 0xe6) == 0xe6;                 // and opmask, ZMM_Hi256, Hi16_ZMM
    case AMX: return (xcr & 0x60000) == 0x60000;              // XTILECFG and XTILEDATA
    case APX: return (xcr & 0x80000) == 0x80000;              // the extended general registers
  }
  return false;
}

#endif

std::vector<std::string> cpu_features() {
  std::vector<std::string> out;
#if defined(__x86_64__) || defined(__i386__)
  // Every instruction set of x86_features.hpp (the names cmake/ records as
  // the variants' needs) that CPUID reports and whose register state the
  // operating system has enabled (XGETBV), each name once.
  const bool osxsave = (cpuid(1, 0).r[ECX] >> 27) & 1u;
  const unsigned long long xcr = xcr0(osxsave);
  const bool avx10 = (cpuid(7, 1).r[EDX] >> 19) & 1u;
  for (const Feature& f : kFeatures) {
    const Cpuid c = cpuid(f.leaf, f.subleaf);
    bool has = false;
    if (!c.valid) {
      has = false;
    } else if (f.reg == AVX10) {
      has = avx10 && (c.r[EBX] & 0xffu) >= f.bit;
    } else {
      has = (c.r[f.reg] >> f.bit) & 1u;
    }
    has = has && state_enabled(f.state, osxsave, xcr);
    if (has && std::find(out.begin(), out.end(), f.name) == out.end()) out.emplace_back(f.name);
  }
#endif
  return out;
}

// "variant:feature,feature|variant:|" -> {variant: [features]}
py::dict parse_table(const std::string& table) {
  py::dict out;
  std::size_t start = 0;
  while (start < table.size()) {
    std::size_t end = table.find('|', start);
    if (end == std::string::npos) end = table.size();
    const std::string entry = table.substr(start, end - start);
    const std::size_t colon = entry.find(':');
    if (colon != std::string::npos) {
      py::list features;
      const std::string list = entry.substr(colon + 1);
      std::size_t s = 0;
      while (s < list.size()) {
        std::size_t e = list.find(',', s);
        if (e == std::string::npos) e = list.size();
        if (e > s) features.append(list.substr(s, e - s));
        s = e + 1;
      }
      out[py::str(entry.substr(0, colon))] = features;
    }
    start = end + 1;
  }
  return out;
}

}  // namespace

#ifndef ADAPTMPC_VARIANT_TABLE
#define ADAPTMPC_VARIANT_TABLE ""
#endif

PYBIND11_MODULE(_cpu, m) {
  m.doc() = "The CPU's instruction sets and those each built variant of adaptmpc's core needs";
  m.def("features", &cpu_features,
        "The x86 instruction sets this CPU and its operating system support, among those the core's variants "
        "may need (empty on other architectures).");
  m.attr("variants") = parse_table(ADAPTMPC_VARIANT_TABLE);
}
