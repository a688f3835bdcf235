#include "tools/cli.h"

#include <unistd.h>
#include <algorithm>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "core/error.h"
#include "core/memory.h"
#include "ooc/chunk_cache.h"
#include "ooc/chunked_mesh.h"
#include "ooc/export.h"
#include "ooc/import/importer.h"
#include "ooc/io/convert.h"
#include "ooc/io/mesh_io.h"
#include "ooc/store/store.h"
#include "ops/compare.h"
#include "ops/mesh_info.h"
#include "ops/simplify.h"
#include "ops/simplify_file.h"
#include "tools/progress.h"
#include "tools/synth.h"

namespace fs = std::filesystem;

namespace meshpipe {

namespace {

const char* kUsage =
    "usage: meshpipe <command> [options]\n"
    "\n"
    "commands:\n"
    "  info FILE|STORE [--json] [--lenient] [--memory SIZE] [--stats]\n"
    "      counts of a PLY, OBJ or STL file as read: vertices, faces by arity, edges,\n"
    "      boundary edges and loops, components, non-manifold edges and vertices (and how\n"
    "      they are split), degenerate faces, bounding box, time and peak memory; for a store\n"
    "      (.mps) also chunks, seam vertices, bytes on disk and compression\n"
    "  import FILE STORE.mps [--memory SIZE] [--chunk-faces N] [--tmp DIR] [--lenient]\n"
    "      turn a PLY, OBJ or STL file of any size into a chunked store, within SIZE of memory\n"
    "  export STORE.mps OUT [--memory SIZE] [--ply-format F] [--stl-ascii]\n"
    "      stream a store back out to PLY, OBJ or STL, seam copies welded\n"
    "  verify STORE.mps\n"
    "      check every checksum, each chunk's topology and the seam tables between chunks\n"
    "  convert IN OUT [--lenient] [--ply-format ascii|binary_little_endian|binary_big_endian]\n"
    "                 [--stl-ascii]\n"
    "      convert between PLY, OBJ and STL, keeping every attribute both formats can hold\n"
    "  run [--memory SIZE] SCRIPT.py [ARGS...]\n"
    "      run a Python pipeline script with the meshpipe module (sys.argv = SCRIPT ARGS);\n"
    "      --memory sets MESHPIPE_MEMORY_BUDGET for the stores it opens\n"
    "  simplify IN OUT (--ratio R | --faces N | --vertices N) [--max-error E]\n"
    "           [--lock-boundary] [--fit N] [--cost volume|quadric] [--memory SIZE]\n"
    "           [--tmp DIR] [--keep-levels] [--keep-unreferenced]\n"
    "      edge-collapse simplification; IN and OUT are both files or both stores (a store is\n"
    "      simplified chunk by chunk within SIZE, seams locked and then regrouped; a file too\n"
    "      big for SIZE goes through a temporary store in DIR, default beside OUT); --fit N\n"
    "      rounds of fitting the vertices to the input at the end (default 2, 0 = off);\n"
    "      --cost: the memoryless volume cost (default, lowest mean error) or the input's\n"
    "      quadrics alone (faster); faces count as they are (a polygon once; the result\n"
    "      is triangles), every property is kept (UVs with their seams); vertices no face\n"
    "      uses are removed unless --keep-unreferenced (--vertices counts them then); says\n"
    "      so if it stops above the target (the error\n"
    "      limit, or no collapse the locks and guards allow); --keep-levels (stores): the\n"
    "      output store keeps the input and every pass as levels of detail (info lists them)\n"
    "  compare A B [--samples N] [--memory SIZE]\n"
    "      Metro-style symmetric surface distance between two files or stores: max\n"
    "      (Hausdorff), mean and RMS, absolute and as % of the bounding-box diagonal;\n"
    "      N area samples a surface (default 10 a face), its vertices, samples along its\n"
    "      edges and a climb from the largest distances to their peaks (for the max);\n"
    "      says where the largest distance is\n"
    "  synth OUT --faces N [--seed S] [--open] [--holes H] [--noise X]\n"
    "      write a scan-like mesh of about N faces (streaming: any size, little memory)\n"
    "  help | --help     this text\n"
    "  --version         the version\n"
    "\n"
    "Errors name the file and the line or byte; exit codes: 0 ok, 1 error, 2 usage,\n"
    "130 cancelled (Ctrl-C).\n";

struct Args {
  std::vector<std::string> positional;
  std::map<std::string, std::string> options;  // --name -> value ("" for flags)
};

class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Parse `argv[first..]`; `with_value` lists the options that take a value.
Args parse(int argc, char** argv, int first, const std::vector<std::string>& with_value,
           const std::vector<std::string>& flags) {
  Args a;
  for (int i = first; i < argc; ++i) {
    std::string s = argv[i];
    if (s.rfind("--", 0) == 0 && s.size() > 2) {
      std::string name = s.substr(2), value;
      auto eq = name.find('=');
      if (eq != std::string::npos) {
        value = name.substr(eq + 1);
        name = name.substr(0, eq);
      }
      const bool takes = std::find(with_value.begin(), with_value.end(), name) != with_value.end();
      const bool flag = std::find(flags.begin(), flags.end(), name) != flags.end();
      if (!takes && !flag) throw UsageError("unknown option --" + name);
      if (takes && eq == std::string::npos) {
        if (i + 1 >= argc) throw UsageError("option --" + name + " needs a value");
        value = argv[++i];
      }
      a.options[name] = value;
    } else {
      a.positional.push_back(s);
    }
  }
  return a;
}

uint64_t parse_count(const std::string& name, const std::string& v) {
  // Accept 1000000, 1e6, 10M, 2k, 1G.
  char* end = nullptr;
  double x = std::strtod(v.c_str(), &end);
  std::string suffix = end ? std::string(end) : "";
  if (suffix == "k" || suffix == "K")
    x *= 1e3;
  else if (suffix == "m" || suffix == "M")
    x *= 1e6;
  else if (suffix == "g" || suffix == "G")
    x *= 1e9;
  else if (!suffix.empty())
    throw UsageError("--" + name + ": not a number: " + v);
  if (!(x >= 0) || x > 1e15) throw UsageError("--" + name + ": out of range: " + v);
  return static_cast<uint64_t>(x + 0.5);
}

ReadOptions read_options(const Args& a, const std::string& label) {
  ReadOptions o;
  o.lenient = a.options.count("lenient") > 0;
  o.progress = terminal_progress(label);
  return o;
}

uint64_t memory_option(const Args& a) {
  auto it = a.options.find("memory");
  return it == a.options.end() ? 0 : parse_memory_size(it->second);
}

void print_cache_stats(const CacheStats& s) {
  std::printf(
      "cache: budget %.1f MiB, %llu hits, %llu misses, %llu evictions, %llu write-backs, "
      "read %.1f MiB, written %.1f MiB, peak resident %.1f MiB\n",
      s.budget_bytes / 1048576.0, (unsigned long long)s.hits, (unsigned long long)s.misses,
      (unsigned long long)s.evictions, (unsigned long long)s.writebacks, s.bytes_read / 1048576.0,
      s.bytes_written / 1048576.0, s.peak_resident_bytes / 1048576.0);
}

int cmd_info(int argc, char** argv) {
  Args a = parse(argc, argv, 2, {"memory"}, {"json", "lenient", "stats"});
  if (a.positional.size() != 1) throw UsageError("info takes one FILE or STORE");
  const std::string& path = a.positional[0];
  MeshInfo info;
  CacheStats stats;
  const bool store = std::filesystem::is_directory(path);
  if (store)
    info = store_info(path, memory_option(a), terminal_progress("scanning"), &stats);
  else
    info = mesh_info(path, read_options(a, "reading"));
  if (a.options.count("json"))
    std::printf("%s\n", to_json(info).c_str());
  else
    std::printf("%s", to_text(info).c_str());
  if (store && a.options.count("stats")) print_cache_stats(stats);
  return 0;
}

int cmd_import(int argc, char** argv) {
  Args a = parse(argc, argv, 2, {"memory", "chunk-faces", "tmp"}, {"lenient", "stats"});
  if (a.positional.size() != 2) throw UsageError("import takes FILE and STORE");
  ImportOptions o;
  o.memory_budget = memory_option(a);
  if (a.options.count("chunk-faces"))
    o.chunk_faces = static_cast<uint32_t>(parse_count("chunk-faces", a.options["chunk-faces"]));
  if (a.options.count("tmp")) o.tmp_dir = a.options["tmp"];
  o.read.lenient = a.options.count("lenient") > 0;
  o.progress = terminal_progress("importing");
  ImportReport r = import_mesh(a.positional[0], a.positional[1], o);
  std::printf(
      "%s -> %s: %llu vertices, %llu faces, %llu edges (%llu boundary) in %llu chunks "
      "(%llu-%llu faces each), %llu seam vertices; %.1f MiB on disk (%.2fx compression); "
      "%.2f s (%.2f M faces/s), peak memory %.1f MiB\n",
      a.positional[0].c_str(), a.positional[1].c_str(), (unsigned long long)r.vertices,
      (unsigned long long)r.faces, (unsigned long long)r.edges,
      (unsigned long long)r.boundary_edges, (unsigned long long)r.chunks,
      (unsigned long long)r.min_chunk_faces, (unsigned long long)r.max_chunk_faces,
      (unsigned long long)r.seam_vertices, r.bytes_on_disk / 1048576.0,
      r.bytes_on_disk ? double(r.raw_bytes) / double(r.bytes_on_disk) : 0.0, r.seconds,
      r.seconds > 0 ? r.faces / r.seconds / 1e6 : 0.0, r.peak_rss_bytes / 1048576.0);
  if (r.degenerate_faces || r.nonmanifold_edges || r.split_vertices)
    std::printf(
        "  repaired: %llu degenerate faces dropped, %llu non-manifold edges cut, %llu "
        "vertices split\n",
        (unsigned long long)r.degenerate_faces, (unsigned long long)r.nonmanifold_edges,
        (unsigned long long)r.split_vertices);
  if (r.read.skipped_faces || r.read.skipped_vertices)
    std::printf("  skipped (lenient): %llu faces, %llu bad vertices\n",
                (unsigned long long)r.read.skipped_faces,
                (unsigned long long)r.read.skipped_vertices);
  if (a.options.count("stats")) {
    std::printf("  passes:");
    for (auto& [name, secs] : r.pass_seconds) std::printf(" %s %.2f s", name.c_str(), secs);
    std::printf("; temporary space %.1f MiB\n", r.temp_bytes / 1048576.0);
  }
  return 0;
}

int cmd_export(int argc, char** argv) {
  Args a = parse(argc, argv, 2, {"memory", "ply-format"}, {"stl-ascii", "stats"});
  if (a.positional.size() != 2) throw UsageError("export takes STORE and OUT");
  ExportOptions o;
  o.memory_budget = memory_option(a);
  if (a.options.count("ply-format")) o.write.ply_format = a.options["ply-format"];
  o.write.stl_binary = a.options.count("stl-ascii") == 0;
  o.progress = terminal_progress("exporting");
  format_from_path(a.positional[1]);
  ExportReport r = export_store(a.positional[0], a.positional[1], o);
  std::printf("%s -> %s: %llu vertices, %llu faces in %.2f s, peak memory %.1f MiB\n",
              a.positional[0].c_str(), a.positional[1].c_str(), (unsigned long long)r.vertices,
              (unsigned long long)r.faces, r.seconds, peak_rss_bytes() / 1048576.0);
  if (a.options.count("stats")) print_cache_stats(r.cache);
  return 0;
}

int cmd_verify(int argc, char** argv) {
  Args a = parse(argc, argv, 2, {}, {});
  if (a.positional.size() != 1) throw UsageError("verify takes one STORE");
  VerifyReport r = verify_store(a.positional[0], terminal_progress("verifying"));
  for (auto& p : r.problems) std::printf("%s\n", p.c_str());
  std::printf("%s: %llu chunks, %.1f MiB checked: %s\n", a.positional[0].c_str(),
              (unsigned long long)r.chunks_checked, r.bytes_checked / 1048576.0,
              r.ok() ? "ok" : (std::to_string(r.problems.size()) + " problems").c_str());
  return r.ok() ? 0 : 1;
}

int cmd_convert(int argc, char** argv) {
  Args a = parse(argc, argv, 2, {"ply-format"}, {"lenient", "stl-ascii"});
  if (a.positional.size() != 2) throw UsageError("convert takes IN and OUT");
  const std::string& in = a.positional[0];
  const std::string& out = a.positional[1];
  format_from_path(in);
  format_from_path(out);
  if (std::filesystem::exists(out) && std::filesystem::equivalent(in, out))
    throw InvalidArgument("convert: IN and OUT are the same file: " + in);
  WriteOptions wo;
  if (a.options.count("ply-format")) wo.ply_format = a.options["ply-format"];
  wo.stl_binary = a.options.count("stl-ascii") == 0;
  // (outputs are written under a partial name and appear only when complete: a failure
  // leaves what was at OUT before)
  ConvertReport r = convert_file(in, out, read_options(a, "converting"), wo);
  std::printf("%s -> %s: %llu vertices, %llu faces in %.3f s (%d pass%s), peak memory %.1f MiB\n",
              in.c_str(), out.c_str(), static_cast<unsigned long long>(r.vertices),
              static_cast<unsigned long long>(r.faces), r.seconds, r.passes,
              r.passes > 1 ? "es" : "", peak_rss_bytes() / 1048576.0);
  for (auto& w : r.read.warnings) std::printf("  warning: %s\n", w.c_str());
  if (r.read.skipped_faces || r.read.skipped_vertices)
    std::printf("  skipped (lenient): %llu faces, %llu bad vertices\n",
                static_cast<unsigned long long>(r.read.skipped_faces),
                static_cast<unsigned long long>(r.read.skipped_vertices));
  return 0;
}

int cmd_synth(int argc, char** argv) {
  Args a = parse(argc, argv, 2, {"faces", "seed", "holes", "noise", "ply-format"},
                 {"open", "closed", "stl-ascii"});
  if (a.positional.size() != 1) throw UsageError("synth takes one OUT file");
  if (!a.options.count("faces")) throw UsageError("synth needs --faces N");
  const std::string& out = a.positional[0];
  SynthOptions o;
  o.faces = parse_count("faces", a.options["faces"]);
  if (a.options.count("seed")) o.seed = parse_count("seed", a.options["seed"]);
  if (a.options.count("holes"))
    o.holes = static_cast<int>(parse_count("holes", a.options["holes"]));
  if (a.options.count("noise")) o.noise = std::stod(a.options["noise"]);
  o.closed = a.options.count("open") == 0;
  o.progress = terminal_progress("generating");
  WriteOptions wo;
  if (a.options.count("ply-format")) wo.ply_format = a.options["ply-format"];
  wo.stl_binary = a.options.count("stl-ascii") == 0;
  auto writer = make_writer(out, wo);
  const SynthStats s = synthesize_scan(*writer, o);
  std::printf(
      "%s: %llu vertices (%llu referenced), %llu triangles, %llu holes, %s surface, seed %llu, "
      "%.3f s (%.1f M faces/s), peak memory %.1f MiB\n",
      out.c_str(), static_cast<unsigned long long>(s.vertices),
      static_cast<unsigned long long>(s.referenced_vertices),
      static_cast<unsigned long long>(s.faces), static_cast<unsigned long long>(s.holes),
      o.closed ? "closed" : "open", static_cast<unsigned long long>(o.seed), s.seconds,
      s.seconds > 0 ? s.faces / s.seconds / 1e6 : 0.0, peak_rss_bytes() / 1048576.0);
  return 0;
}

bool is_store_dir(const std::string& p) {
  return fs::is_directory(p) && fs::exists(fs::path(p) / "manifest.json");
}

/// A mesh for compare: a store opened under `budget`, or a file loaded in memory.
ChunkedMesh open_any(const std::string& p, uint64_t budget) {
  if (is_store_dir(p)) return ChunkedMesh::open(p, budget);
  return ChunkedMesh::load(p);
}

int cmd_simplify(int argc, char** argv) {
  Args a = parse(argc, argv, 2,
                 {"ratio", "faces", "vertices", "max-error", "fit", "cost", "memory", "tmp"},
                 {"lock-boundary", "stats", "keep-levels", "keep-unreferenced"});
  if (a.positional.size() != 2) throw UsageError("simplify takes IN and OUT");
  const std::string &in = a.positional[0], &out = a.positional[1];
  SimplifyOptions o;
  auto num = [&](const char* k) { return std::stod(a.options[k]); };
  if (a.options.count("ratio")) o.ratio = num("ratio");
  if (a.options.count("faces")) o.n_faces = static_cast<uint64_t>(num("faces"));
  if (a.options.count("vertices")) o.n_vertices = static_cast<uint64_t>(num("vertices"));
  if (a.options.count("max-error")) o.max_error = num("max-error");
  if (!o.ratio && !o.n_faces && !o.n_vertices && !o.max_error)
    throw UsageError("simplify needs a target: --ratio, --faces, --vertices or --max-error");
  if (o.max_error && !o.ratio && !o.n_faces && !o.n_vertices) o.n_faces = 1;
  o.lock_boundary = a.options.count("lock-boundary") > 0;
  o.keep_levels = a.options.count("keep-levels") > 0;
  o.keep_unreferenced = a.options.count("keep-unreferenced") > 0;
  if (o.keep_levels && !is_store_dir(in))
    throw UsageError(
        "simplify: --keep-levels keeps the levels in the output store: IN and OUT must be "
        "stores (import first)");
  if (a.options.count("cost")) {
    try {
      o.cost = parse_simplify_cost(a.options["cost"]);
    } catch (const InvalidArgument&) {
      throw UsageError("simplify: --cost takes volume or quadric, not '" + a.options["cost"] + "'");
    }
  }
  if (a.options.count("fit")) {
    const double f = num("fit");
    if (!(f >= 0 && f <= 16 && f == std::floor(f)))
      throw UsageError("simplify: --fit takes a whole number of rounds from 0 to 16");
    o.fit_iterations = static_cast<unsigned>(f);
  }
  o.progress = terminal_progress("simplifying");
  SimplifyFileOptions so;
  so.simplify = o;
  so.memory_budget = memory_option(a);
  if (a.options.count("tmp")) so.tmp_dir = a.options["tmp"];
  so.import_progress = terminal_progress("importing");
  so.export_progress = terminal_progress("exporting");
  const SimplifyFileResult fr = simplify_file(in, out, so);
  const SimplifyResult& r = fr.simplify;
  if (fr.out_of_core)
    std::printf(
        "%s: about %llu faces did not fit %.0f MiB in memory: simplified out of core "
        "through %s\n",
        in.c_str(), (unsigned long long)fr.estimated_faces,
        (so.memory_budget ? so.memory_budget : default_memory_budget()) / 1048576.0,
        fr.via.c_str());
  std::printf(
      "%s -> %s: %llu -> %llu faces, %llu -> %llu vertices, %llu collapses, max collapse "
      "error %.6g, %.2f s, peak memory %.1f MiB\n",
      in.c_str(), out.c_str(), (unsigned long long)r.faces_before,
      (unsigned long long)r.faces_after, (unsigned long long)r.vertices_before,
      (unsigned long long)r.vertices_after, (unsigned long long)r.collapses, r.max_error, r.seconds,
      peak_rss_bytes() / 1048576.0);
  if (r.unreferenced_removed)
    std::printf("  removed %llu vertices no face used (--keep-unreferenced keeps them)\n",
                (unsigned long long)r.unreferenced_removed);
  for (size_t i = 0; i < r.passes.size(); ++i)
    std::printf(
        "  pass %zu: %llu chunks, %llu -> %llu faces, error budget %.6g, %.2f s\n", i + 1,
        (unsigned long long)r.passes[i].chunks, (unsigned long long)r.passes[i].faces_before,
        (unsigned long long)r.passes[i].faces_after, r.passes[i].error_limit, r.passes[i].seconds);
  if (o.keep_levels)
    std::printf("  kept %zu levels of detail in %s (the input and each pass)\n",
                r.passes.size() + 1, out.c_str());
  // (--max-error alone aims at 1 face: the limit is the target then)
  const bool error_only = o.max_error > 0 && o.n_faces == 1 && !a.options.count("faces");
  if (!r.target_met() && !error_only) {
    const bool by_vertices = r.target_vertices > 0;
    const unsigned long long target = by_vertices ? r.target_vertices : r.target_faces;
    const char* what = by_vertices ? "vertices" : "faces";
    if (o.max_error > 0)
      std::printf(
          "stopped above the target of %llu %s: at the error limit %.6g (or where the "
          "locks and guards allow no collapse)\n",
          target, what, o.max_error);
    else
      std::printf(
          "stopped above the target of %llu %s: no collapse is left that the locks and "
          "guards allow (locked or boundary vertices, zero-area faces, the quality limits)\n",
          target, what);
  }
  return 0;
}

int cmd_compare(int argc, char** argv) {
  Args a = parse(argc, argv, 2, {"samples", "memory", "seed"}, {});
  if (a.positional.size() != 2) throw UsageError("compare takes A and B");
  CompareOptions o;
  if (a.options.count("samples")) o.samples = std::stoull(a.options["samples"]);
  if (a.options.count("seed")) o.seed = std::stoull(a.options["seed"]);
  const uint64_t budget = memory_option(a);
  o.memory_budget = budget;
  o.progress = terminal_progress("comparing");
  ChunkedMesh A = open_any(a.positional[0], budget), B = open_any(a.positional[1], budget);
  CompareResult r = compare_meshes(A, B, o);
  std::printf("A = %s, B = %s\n%s", a.positional[0].c_str(), a.positional[1].c_str(),
              to_text(r).c_str());
  return 0;
}

/// meshpipe run [--memory SIZE] SCRIPT [ARGS...]: exec the Python interpreter the module was
/// built for, with the build tree's module first on the path when it is there.
int cmd_run(int argc, char** argv) {
  int i = 2;
  std::string memory;
  while (i < argc && std::strncmp(argv[i], "--", 2) == 0) {
    const std::string o = argv[i];
    if (o == "--memory" && i + 1 < argc) {
      memory = argv[i + 1];
      parse_memory_size(memory);  // a bad size is a usage error here, not in the script
      i += 2;
    } else {
      throw UsageError("run: unknown option " + o + " (options go before the script)");
    }
  }
  if (i >= argc) throw UsageError("run: a script is needed");
  if (!fs::exists(argv[i])) throw IoError(std::string(argv[i]) + ": no such script");
  if (!memory.empty()) ::setenv("MESHPIPE_MEMORY_BUDGET", memory.c_str(), 1);
#ifdef MESHPIPE_BUILD_PYTHONPATH
  if (fs::exists(std::string(MESHPIPE_BUILD_PYTHONPATH) + "/meshpipe/__init__.py")) {
    std::string path = MESHPIPE_BUILD_PYTHONPATH;
    if (const char* old = std::getenv("PYTHONPATH"); old && *old) path += std::string(":") + old;
    ::setenv("PYTHONPATH", path.c_str(), 1);
  }
#endif
  std::vector<char*> args;
  std::string python = MESHPIPE_PYTHON;
  args.push_back(python.data());
  for (int k = i; k < argc; ++k) args.push_back(argv[k]);
  args.push_back(nullptr);
  std::fflush(nullptr);
  ::execv(python.c_str(), args.data());
  throw IoError(python + ": cannot run the Python interpreter: " + std::strerror(errno));
}

}  // namespace

int run_cli(int argc, char** argv) {
  install_interrupt_handler();
  if (argc < 2) {
    std::fputs(kUsage, stderr);
    return 2;
  }
  const std::string cmd = argv[1];
  try {
    if (cmd == "help" || cmd == "--help" || cmd == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    if (cmd == "--version" || cmd == "version") {
      std::printf("meshpipe 0.1.0\n");
      return 0;
    }
    if (cmd == "info") return cmd_info(argc, argv);
    if (cmd == "convert") return cmd_convert(argc, argv);
    if (cmd == "synth") return cmd_synth(argc, argv);
    if (cmd == "import") return cmd_import(argc, argv);
    if (cmd == "export") return cmd_export(argc, argv);
    if (cmd == "verify") return cmd_verify(argc, argv);
    if (cmd == "run") return cmd_run(argc, argv);
    if (cmd == "simplify") return cmd_simplify(argc, argv);
    if (cmd == "compare") return cmd_compare(argc, argv);
    throw UsageError("unknown command '" + cmd + "'");
  } catch (const UsageError& e) {
    std::fprintf(stderr, "meshpipe: %s\n\n%s", e.what(), kUsage);
    return 2;
  } catch (const Cancelled&) {
    std::fprintf(stderr, "\nmeshpipe: cancelled\n");
    return 130;
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "meshpipe: out of memory\n");
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "meshpipe: error: %s\n", e.what());
    return 1;
  }
}

}  // namespace meshpipe
