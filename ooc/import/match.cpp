// Import pass 5: seam vertex copies and border twins matched by global ids.
#include "ooc/import/import_run.h"

namespace meshpipe {
namespace import_detail {

void Import::match_seams() {
  // A range holds the records whose global id (a border: its lower endpoint) falls in it:
  // every copy of a seam vertex and every record of a border is in the same range, so each
  // range is matched alone. Ranges are cut from the histogram so that each one's match
  // fits what the kept chunks leave of the budget (less an eighth for buffers).
  const uint64_t match_avail = budget - budget / 8;
  const uint64_t match_room =
      std::max<uint64_t>(budget / 8, kept_bytes < match_avail ? match_avail - kept_bytes : 0);
  std::vector<std::pair<uint64_t, uint64_t>> ranges;  // [lo, hi) of global ids
  {
    uint64_t lo = 0, cost = 0;
    for (uint32_t k = 0; k < kMatchBins; ++k) {
      if (cost > 0 && cost + match_cost[k] > match_room) {
        ranges.emplace_back(lo, k * bin_width);
        lo = k * bin_width;
        cost = 0;
      }
      cost += match_cost[k];
    }
    ranges.emplace_back(lo, ~uint64_t(0));
  }
  rep.match_ranges = ranges.size();
  SeamMatchStats match_stats;
  tables = std::make_unique<SeqWriter>(tmp + "/seam_tables.bin");
  tables_at.assign(L, {});
  {
    const ReadFd rfile(records->path());
    std::vector<char> blob;
    for (auto [lo, hi] : ranges) {
      std::vector<SeamRecords> part(L);
      for (uint32_t c = 0; c < L; ++c) {
        blob.resize(records_at[c].second);
        rfile.read(records_at[c].first, blob.size(), blob.data());
        get_seam_records(blob, rfile.path(), records_at[c].first, c, lo, hi, part[c]);
      }
      SeamMatchStats st;
      std::vector<SeamTable> seams = meshpipe::match_seams(part, &st);
      release(part);
      match_stats.seam_vertices += st.seam_vertices;
      match_stats.matched_borders += st.matched_borders;
      match_stats.unmatched_borders += st.unmatched_borders;
      for (uint32_t c = 0; c < L; ++c) {
        if (seams[c].n_seam_vertices() == 0 && seams[c].n_border_halfedges() == 0) continue;
        put_seam_table(seams[c], blob);
        tables_at[c].emplace_back(tables->bytes(), blob.size());
        tables->write(blob.data(), blob.size());
        release(seams[c].vertex_local);  // as we go: these add up over thousands of chunks
        release(seams[c].vertex_global);
        release(seams[c].vertex_owner);
        release(seams[c].copy_offsets);
        release(seams[c].copy_chunks);
        release(seams[c].border_halfedge);
        release(seams[c].twin_chunk);
        release(seams[c].twin_halfedge);
      }
      release_free_memory();
    }
  }
  tables->close();
  temp_bytes += tables->bytes();
  rep.unmatched_borders = match_stats.unmatched_borders;
  distinct_seam = match_stats.seam_vertices;
  matched = match_stats.matched_borders;
}

}  // namespace import_detail
}  // namespace meshpipe
