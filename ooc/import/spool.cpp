// Import pass 1: the input streamed into the vertex and face record files.
#include "ooc/import/import_run.h"

namespace meshpipe {
namespace import_detail {

void Import::spool_input() {
  spool = std::make_unique<SpoolSink>(tmp);
  {
    ReadOptions ro = opt.read;
    ro.progress = [&](double f) {
      report(0.3 * f);
      return true;
    };
    rep.read = read_stream(input, *spool, ro);
  }
  header = spool->header;
  nv = spool->n_vertices;
  nf = spool->n_faces;
  rep.input_vertices = nv;
  rep.input_faces = nf;
  rec = spool->record_doubles * sizeof(double);
  fcomp = spool->fcomp;
  ccomp = spool->ccomp;
  ib = spool->index_bytes;
  vpath = tmp + "/vertices.bin";
  fpath = tmp + "/faces.bin";
  temp_bytes = spool->vfile.bytes() + spool->ffile.bytes();
  // Face records are read in batches of this many bytes; routing has `tokens` in flight.
  route_threads = hw;
  tokens = 2 * route_threads;
  batch_bytes =
      static_cast<size_t>(std::clamp<uint64_t>(budget / 16 / tokens, 256 << 10, 16 << 20));
}

}  // namespace import_detail
}  // namespace meshpipe
