// Import pass 3: every face to its leaf's bucket, every vertex's leaves marked (the routing of
// Cignoni et al. 2003 and Nexus, cited in importer.cpp).
#include "ooc/import/import_run.h"

namespace meshpipe {
namespace import_detail {

void Import::route() {
  // A pipeline: read a batch of face records (serial), find each face's leaf (parallel, each
  // task with its own vertex page cache), then mark the vertices' leaves and append the
  // faces to their buckets in file order (serial), which keeps the buckets independent of
  // scheduling.
  lpath = tmp + "/vertex_leaf.bin";
  // Blocks of B/8 in all; small ones only for many leaves (billions of faces).
  const size_t block = std::clamp<size_t>(budget / 8 / L, 1024, 1 << 20);
  buckets = std::make_unique<Buckets>(tmp + "/buckets->bin", L, block);
  {
    tbb::task_arena route_arena(route_threads);
    Pool<PagedFile> pos_caches([&] {
      return std::make_unique<PagedFile>(
          vpath, kPage, std::max<uint64_t>(kPage, budget / 4 / route_threads), false);
    });
    PagedFile leafs(lpath, kPage, std::max<uint64_t>(kPage, budget / 8), true);
    FaceReader fr(fpath, ib, fcomp, ccomp, nf);
    // Batch slots, used round robin: the last stage is serial in order, so when batch
    // k + tokens enters, batch k has left the pipeline.
    std::vector<FaceBatchBuf> slots(tokens);
    uint64_t next_slot = 0;
    auto read_batch = [&](tbb::flow_control& fc) -> FaceBatchBuf* {
      FaceBatchBuf* b = &slots[next_slot++ % slots.size()];
      if (!fr.next(*b, batch_bytes)) {
        fc.stop();
        return nullptr;
      }
      return b;
    };
    auto find_leaves = [&](FaceBatchBuf* b) {
      auto pos = pos_caches.take();
      std::vector<uint64_t> tmp_idx;
      b->leaf.resize(b->count());
      for (size_t i = 0; i < b->count(); ++i)
        b->leaf[i] = is_dropped(*b, i, tmp_idx) ? kDropped : tree.leaf(centroid(*pos, rec, *b, i));
      return b;
    };
    auto append_faces = [&](FaceBatchBuf* b) {
      for (size_t i = 0; i < b->count(); ++i) {
        const uint32_t leaf = b->leaf[i];
        // A dropped face marks no vertex as used by its leaf.
        if (leaf == kDropped) {
          ++rep.degenerate_faces;
          continue;
        }
        const uint32_t n = b->arity(i);
        for (uint32_t k = 0; k < n; ++k) {
          const uint64_t v = b->index(i, k);
          uint32_t e;
          leafs.read(v * 4, 4, &e);
          if (e == 0) {
            e = leaf + 1;
            leafs.write(v * 4, 4, &e);
          } else if ((e & ~kMultiBit) != leaf + 1 && !(e & kMultiBit)) {
            e |= kMultiBit;
            leafs.write(v * 4, 4, &e);
          }
        }
        buckets->append(leaf, b->record(i), b->record_bytes(i), true);
      }
      report(0.35 + 0.2 * double(b->first + b->count()) / double(std::max<uint64_t>(1, nf)));
    };
    using tbb::filter_mode;
    route_arena.execute([&] {
      tbb::parallel_pipeline(
          tokens,
          tbb::make_filter<void, FaceBatchBuf*>(filter_mode::serial_in_order, read_batch) &
              tbb::make_filter<FaceBatchBuf*, FaceBatchBuf*>(filter_mode::parallel, find_leaves) &
              tbb::make_filter<FaceBatchBuf*, void>(filter_mode::serial_in_order, append_faces));
    });
    release(slots);
    pos_caches.clear();
    // Unreferenced vertices go to the leaf that contains them.
    ReadFd vr(vpath);
    std::vector<char> vbuf;
    const uint64_t per_read = std::max<uint64_t>(1, batch_bytes / rec);
    for (uint64_t v0 = 0; v0 < nv; v0 += per_read) {
      const uint64_t n = std::min(per_read, nv - v0);
      vbuf.resize(n * rec);
      vr.read(v0 * rec, n * rec, vbuf.data());
      for (uint64_t k = 0; k < n; ++k) {
        const uint64_t v = v0 + k;
        uint32_t e;
        leafs.read(v * 4, 4, &e);
        if (e != 0) continue;
        double p[3];
        std::memcpy(p, vbuf.data() + k * rec, sizeof p);
        const uint32_t leaf = tree.leaf(Eigen::Vector3f(float(p[0]), float(p[1]), float(p[2])));
        char r[12];
        const uint32_t zero = 0;
        std::memcpy(r, &zero, 4);
        std::memcpy(r + 4, &v, 8);
        buckets->append(leaf, r, sizeof r, false);
      }
    }
    leafs.flush();
  }
  // The paged file only holds pages that were written: give it one word per vertex.
  fs::resize_file(lpath, nv * 4);
  buckets->finish();
  temp_bytes += buckets->bytes() + nv * 4;
  fs::remove(fpath);  // routed: the face spool is no longer needed
}

}  // namespace import_detail
}  // namespace meshpipe
