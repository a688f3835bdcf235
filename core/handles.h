// Element handles: 64-bit values holding (chunk id, local index). An in-memory mesh is chunk 0.
#pragma once

#include <cstdint>
#include <functional>
#include <ostream>

namespace meshpipe {

/// Common base of element handles. The high 32 bits are the chunk id, the low 32 bits the index
/// inside the chunk's halfedge mesh. An invalid handle has local index 0xffffffff.
class Handle {
 public:
  static constexpr uint32_t kInvalidIndex = 0xffffffffu;
  constexpr Handle() : id_(kInvalidIndex) {}
  constexpr explicit Handle(uint64_t id) : id_(id) {}
  constexpr Handle(uint32_t chunk, uint32_t index)
      : id_((static_cast<uint64_t>(chunk) << 32) | index) {}
  /// Index inside the chunk (the only part an in-memory mesh uses).
  constexpr uint32_t idx() const { return static_cast<uint32_t>(id_); }
  /// Chunk id (0 for an in-memory mesh).
  constexpr uint32_t chunk() const { return static_cast<uint32_t>(id_ >> 32); }
  /// The whole 64-bit value.
  constexpr uint64_t id() const { return id_; }
  constexpr bool is_valid() const { return idx() != kInvalidIndex; }

 protected:
  uint64_t id_;
};

#define MESHPIPE_HANDLE(Name)                                               \
  class Name : public Handle {                                              \
   public:                                                                  \
    using Handle::Handle;                                                   \
    constexpr bool operator==(const Name& o) const { return id_ == o.id_; } \
    constexpr bool operator!=(const Name& o) const { return id_ != o.id_; } \
    constexpr bool operator<(const Name& o) const { return id_ < o.id_; }   \
  };                                                                        \
  inline std::ostream& operator<<(std::ostream& os, const Name& h) {        \
    return os << #Name "(" << h.chunk() << ":"                              \
              << static_cast<int64_t>(h.is_valid() ? h.idx() : -1) << ")";  \
  }

MESHPIPE_HANDLE(Vertex)
MESHPIPE_HANDLE(Halfedge)
MESHPIPE_HANDLE(Edge)
MESHPIPE_HANDLE(Face)
#undef MESHPIPE_HANDLE

/// Element kinds, used by properties, selections and the store.
enum class ElementKind : uint8_t { Vertex, Halfedge, Edge, Face };

}  // namespace meshpipe

namespace std {
template <>
struct hash<meshpipe::Vertex> {
  size_t operator()(const meshpipe::Vertex& h) const { return std::hash<uint64_t>()(h.id()); }
};
template <>
struct hash<meshpipe::Halfedge> {
  size_t operator()(const meshpipe::Halfedge& h) const { return std::hash<uint64_t>()(h.id()); }
};
template <>
struct hash<meshpipe::Edge> {
  size_t operator()(const meshpipe::Edge& h) const { return std::hash<uint64_t>()(h.id()); }
};
template <>
struct hash<meshpipe::Face> {
  size_t operator()(const meshpipe::Face& h) const { return std::hash<uint64_t>()(h.id()); }
};
}  // namespace std
