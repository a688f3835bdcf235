// What the simplification benchmarks share (bench_simplify, bench_peers): their inputs (the
// bunny and the synthetic scans, made once in a work folder), the comparison they measure
// with, and the table they print, so that their rows can be read side by side.
#pragma once

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "ooc/io/mesh_io.h"
#include "ooc/io/ply_io.h"
#include "ops/compare.h"
#include "tools/synth.h"

namespace meshpipe::bench {

inline double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// "1M" -> 1000000 (suffixes k, M, G).
inline uint64_t parse_count(const std::string& s) {
  const char u = s.back();
  const double m = u == 'M' ? 1e6 : u == 'k' || u == 'K' ? 1e3 : u == 'G' ? 1e9 : 1;
  return uint64_t(std::stod(m == 1 ? s : s.substr(0, s.size() - 1)) * m);
}

/// The median of some times.
inline double median(std::vector<double> t) {
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

/// The work folder: WORK, default /tmp/meshpipe-bench (made if missing).
inline std::string work_dir() {
  const std::string work = std::getenv("WORK") ? std::getenv("WORK") : "/tmp/meshpipe-bench";
  std::filesystem::create_directories(work);
  return work;
}

/// The file of an input size: "bunny" (../shared/data; none if missing, said on stdout), or
/// a synthetic scan of that many faces ("1M"; "1Ms": with its vertices in a random order),
/// made in `work` the first time.
inline std::optional<std::string> input_file(const std::string& size, const std::string& work) {
  namespace fs = std::filesystem;
  if (size == "bunny") {
    const std::string file = std::string(MESHPIPE_SHARED_DATA_DIR) + "/bunny.obj";
    if (fs::exists(file)) return file;
    std::printf("%-10s (no %s)\n", "bunny", file.c_str());
    return std::nullopt;
  }
  const bool shuffle = size.back() == 's';
  const std::string base = shuffle ? size.substr(0, size.size() - 1) : size;
  const std::string base_file = work + "/synth_" + base + ".ply";
  if (!fs::exists(base_file)) {
    SynthOptions so;
    so.faces = parse_count(base);
    so.seed = 11;
    PlyWriter w(base_file);
    synthesize_scan(w, so);
  }
  const std::string file = work + "/synth_" + size + ".ply";
  if (shuffle && !fs::exists(file))
    save_mesh(shuffled_vertices(load_mesh(base_file).mesh, 5), file);
  return file;
}

/// How every row is measured: 10 samples a face of the input, at most 2M a side.
inline CompareOptions compare_options(uint64_t input_faces) {
  CompareOptions co;
  co.samples = std::min<uint64_t>(2000000, 10 * input_faces);
  return co;
}

inline void print_header() {
  std::printf("%-10s %10s %7s %-20s %8s %9s %10s %10s %10s\n", "input", "faces", "target", "tool",
              "time s", "Mfaces/s", "faces out", "max err", "mean err");
}

/// One row: the input, its faces, the target, the tool, its time, the faces it reached and
/// the symmetric error as a fraction of the bounding-box diagonal.
inline void row(const std::string& input, uint64_t faces, double ratio, const char* tool,
                double secs, uint64_t out_faces, const CompareResult& c) {
  const double D = c.diagonal > 0 ? c.diagonal : 1;
  std::printf("%-10s %10llu %6.0f%% %-20s %8.3f %9.2f %10llu %9.4f%% %9.4f%%\n", input.c_str(),
              (unsigned long long)faces, ratio * 100, tool, secs, faces / secs / 1e6,
              (unsigned long long)out_faces, 100 * c.symmetric.max / D, 100 * c.symmetric.mean / D);
  std::fflush(stdout);
}

}  // namespace meshpipe::bench
