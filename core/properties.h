// Named, typed per-element property arrays (PMP style), with shared ownership so that a
// Python object holding a property never dangles.
#pragma once

#include <algorithm>
#include <atomic>
#include <cstring>
#include <memory>
#include <string>
#include <tuple>
#include <typeinfo>
#include <vector>

#include "core/error.h"
#include "core/handles.h"
#include "core/huge_alloc.h"
#include "core/types.h"

namespace meshpipe {

/// The value types a user-visible property may have (the paper's int, float, Vec2, Vec3, Vec4,
/// plus double so that float64 file columns survive). Other C++ types are allowed for
/// internal properties and report `Other`.
enum class PropertyType : uint8_t { Int, Float, Double, Vec2, Vec3, Vec4, Other };

/// The value types of PropertyType, in its order: the one list that every dispatch over the
/// value types (readers, writers, bindings) goes through.
using PropertyValueTypes = std::tuple<int32_t, float, double, Vec2, Vec3, Vec4>;

namespace detail {
template <class T, size_t I = 0>
constexpr PropertyType property_type_at() {
  if constexpr (I == std::tuple_size_v<PropertyValueTypes>)
    return PropertyType::Other;
  else if constexpr (std::is_same_v<T, std::tuple_element_t<I, PropertyValueTypes>>)
    return static_cast<PropertyType>(I);
  else
    return property_type_at<T, I + 1>();
}
template <size_t I, class Fn>
bool visit_type_from(PropertyType t, Fn& fn) {
  if constexpr (I == std::tuple_size_v<PropertyValueTypes>) {
    return false;
  } else {
    if (static_cast<size_t>(t) == I) {
      fn(std::tuple_element_t<I, PropertyValueTypes>{});
      return true;
    }
    return visit_type_from<I + 1>(t, fn);
  }
}
}  // namespace detail

/// PropertyType of C++ type T (Other for types outside PropertyValueTypes).
template <class T>
constexpr PropertyType property_type_of() {
  return detail::property_type_at<T>();
}

/// Calls fn(T{}) with the C++ value type of `t`; false (fn not called) for Other.
template <class Fn>
bool visit_property_type(PropertyType t, Fn&& fn) {
  return detail::visit_type_from<0>(t, fn);
}

/// Calls fn(T{}) for every type of PropertyValueTypes, in order.
template <class Fn>
void for_each_property_type(Fn&& fn) {
  std::apply([&](auto... v) { (fn(v), ...); }, PropertyValueTypes{});
}

/// The value a property element takes when none is given: zero for numbers and vectors (Eigen
/// leaves its vectors uninitialized otherwise), T{} for other types.
template <class T>
T zero_value() {
  if constexpr (std::is_base_of_v<Eigen::MatrixBase<T>, T>)
    return T::Zero();
  else
    return T{};
}

/// Name of a property type ("int", "float", "double", "vec2", "vec3", "vec4", "other").
const char* property_type_name(PropertyType t);

/// Type-erased property array.
class BasePropertyArray {
 public:
  explicit BasePropertyArray(std::string name) : name_(std::move(name)) {}
  virtual ~BasePropertyArray() = default;
  virtual void reserve(size_t n) = 0;
  virtual void resize(size_t n) = 0;
  virtual void push_back() = 0;
  virtual void swap(size_t i0, size_t i1) = 0;
  /// Copy element `from` of `src` (same type) into element `to` of this array.
  virtual void copy_from(const BasePropertyArray& src, size_t from, size_t to) = 0;
  /// True if elements `i` and `j` hold the same bytes.
  virtual bool same_value(size_t i, size_t j) const = 0;
  /// Exchange the values (all of them, and the sizes) with `other`, an array of the same type.
  virtual void swap_values(BasePropertyArray& other) = 0;
  /// Components of a value as floats: 1 for a number, N for an N-vector, 0 for other types.
  virtual int float_components() const = 0;
  /// Element `i` as float_components() floats.
  virtual void to_floats(size_t i, float* out) const = 0;
  virtual std::shared_ptr<BasePropertyArray> clone() const = 0;
  virtual std::shared_ptr<BasePropertyArray> empty_clone() const = 0;
  virtual size_t size() const = 0;
  /// Bytes the array holds in memory (its capacity).
  virtual size_t bytes() const = 0;
  virtual PropertyType type() const = 0;
  virtual const std::type_info& type_info() const = 0;
  const std::string& name() const { return name_; }
  /// True while a mesh holds the array; false once it was removed from the mesh (or the mesh
  /// was cleared, replaced or destroyed). A detached array keeps its values but no longer
  /// follows the mesh.
  bool attached() const { return attached_; }
  void set_attached(bool a) { attached_ = a; }
  /// Holders of raw pointers into the buffer (numpy views) count themselves here while they
  /// live, so that code about to resize the array can refuse (the array itself does not look).
  int exports() const { return exports_.load(std::memory_order_relaxed); }
  void add_export(int delta) const { exports_.fetch_add(delta, std::memory_order_relaxed); }

 private:
  std::string name_;
  bool attached_ = false;
  mutable std::atomic<int> exports_{0};
};

template <class T>
class PropertyArray : public BasePropertyArray {
 public:
  PropertyArray(std::string name, T default_value)
      : BasePropertyArray(std::move(name)), default_(std::move(default_value)) {}
  // (buffers of 1 MiB and more on huge pages of their own, advised when mapped and handed
  // back when freed: see HugeAllocator; bytes() counts the whole pages they take)
  void reserve(size_t n) override { data_.reserve(n); }
  void resize(size_t n) override {
    if (n > data_.capacity()) data_.reserve(std::max(n, 2 * data_.capacity()));
    data_.resize(n, default_);
  }
  void push_back() override {
    if (data_.size() == data_.capacity()) data_.reserve(std::max<size_t>(16, 2 * data_.size()));
    data_.push_back(default_);
  }
  void swap(size_t i0, size_t i1) override { std::swap(data_[i0], data_[i1]); }
  void copy_from(const BasePropertyArray& src, size_t from, size_t to) override {
    data_[to] = static_cast<const PropertyArray<T>&>(src).data_[from];
  }
  bool same_value(size_t i, size_t j) const override {
    return std::memcmp(&data_[i], &data_[j], sizeof(T)) == 0;
  }
  void swap_values(BasePropertyArray& other) override {
    data_.swap(static_cast<PropertyArray<T>&>(other).data_);
  }
  int float_components() const override {
    if constexpr (std::is_arithmetic_v<T>)
      return 1;
    else if constexpr (std::is_base_of_v<Eigen::MatrixBase<T>, T>)
      return int(T::SizeAtCompileTime);
    else
      return 0;
  }
  void to_floats(size_t i, float* out) const override {
    if constexpr (std::is_arithmetic_v<T>) {
      out[0] = float(data_[i]);
    } else if constexpr (std::is_base_of_v<Eigen::MatrixBase<T>, T>) {
      for (int k = 0; k < int(T::SizeAtCompileTime); ++k) out[k] = float(data_[i][k]);
    } else {
      (void)i, (void)out;
    }
  }
  std::shared_ptr<BasePropertyArray> clone() const override {
    auto c = std::make_shared<PropertyArray<T>>(name(), default_);
    c->data_.reserve(data_.size());
    c->data_.insert(c->data_.end(), data_.begin(), data_.end());
    return c;
  }
  std::shared_ptr<BasePropertyArray> empty_clone() const override {
    return std::make_shared<PropertyArray<T>>(name(), default_);
  }
  size_t size() const override { return data_.size(); }
  size_t bytes() const override {
    return HugeAllocator<T>::footprint(data_.capacity() * sizeof(T));
  }
  PropertyType type() const override { return property_type_of<T>(); }
  const std::type_info& type_info() const override { return typeid(T); }

  HugeVector<T>& vector() { return data_; }
  const HugeVector<T>& vector() const { return data_; }
  const T& default_value() const { return default_; }

 private:
  HugeVector<T> data_;
  T default_;
};

/// A typed handle on one property array; index it with an element handle of kind `H`.
template <class H, class T>
class Property {
 public:
  Property() = default;
  explicit Property(std::shared_ptr<PropertyArray<T>> a) : array_(std::move(a)) {}
  explicit operator bool() const { return array_ != nullptr; }
  T& operator[](H h) { return array_->vector()[h.idx()]; }
  const T& operator[](H h) const { return array_->vector()[h.idx()]; }
  /// Raw access by local index.
  T& operator[](size_t i) { return array_->vector()[i]; }
  const T& operator[](size_t i) const { return array_->vector()[i]; }
  /// Checked access: throws InvalidArgument for a handle out of range.
  T& at(H h) {
    if (!h.is_valid() || h.idx() >= array_->size())
      throw InvalidArgument("property '" + name() + "': element index out of range");
    return array_->vector()[h.idx()];
  }
  HugeVector<T>& vector() { return array_->vector(); }
  const HugeVector<T>& vector() const { return array_->vector(); }
  T* data() { return array_->vector().data(); }
  const std::string& name() const { return array_->name(); }
  const std::shared_ptr<PropertyArray<T>>& array() const { return array_; }

 private:
  std::shared_ptr<PropertyArray<T>> array_;
};

/// The properties of one element kind: arrays of equal length, kept in step.
class PropertyContainer {
 public:
  PropertyContainer() = default;
  PropertyContainer(const PropertyContainer& o) { *this = o; }
  PropertyContainer& operator=(const PropertyContainer& o) {
    if (this != &o) {
      clear();
      for (auto& a : o.arrays_) adopt(a->clone());
      size_ = o.size_;
    }
    return *this;
  }
  PropertyContainer(PropertyContainer&& o) noexcept
      : arrays_(std::move(o.arrays_)), size_(o.size_) {
    o.arrays_.clear();
    o.size_ = 0;
  }
  PropertyContainer& operator=(PropertyContainer&& o) noexcept {
    if (this != &o) {
      clear();
      arrays_ = std::move(o.arrays_);
      size_ = o.size_;
      o.arrays_.clear();
      o.size_ = 0;
    }
    return *this;
  }
  ~PropertyContainer() { clear(); }

  /// Add a property; throws InvalidArgument if the name is taken.
  template <class T>
  std::shared_ptr<PropertyArray<T>> add(const std::string& name, const T& def = zero_value<T>()) {
    if (find(name)) throw InvalidArgument("property '" + name + "' already exists");
    auto a = std::make_shared<PropertyArray<T>>(name, def);
    a->resize(size_);
    adopt(a);
    return a;
  }
  /// The property of that name and type, or null.
  template <class T>
  std::shared_ptr<PropertyArray<T>> get(const std::string& name) const {
    auto a = find(name);
    if (!a || a->type_info() != typeid(T)) return nullptr;
    return std::static_pointer_cast<PropertyArray<T>>(a);
  }
  /// Get or add.
  template <class T>
  std::shared_ptr<PropertyArray<T>> get_or_add(const std::string& name,
                                               const T& def = zero_value<T>()) {
    auto a = find(name);
    if (a && a->type_info() != typeid(T))
      throw InvalidArgument("property '" + name + "' exists with type " +
                            property_type_name(a->type()));
    return a ? std::static_pointer_cast<PropertyArray<T>>(a) : add<T>(name, def);
  }
  /// Add an array of the same name, type and default value as `like`, sized to this
  /// container, and return it (an array of that name already here is returned as is if it has
  /// the same type). @throws InvalidArgument if the name exists with another type
  std::shared_ptr<BasePropertyArray> add_like(const BasePropertyArray& like) {
    if (auto a = find(like.name())) {
      if (a->type_info() != like.type_info())
        throw InvalidArgument("property '" + like.name() + "' exists with another type");
      return a;
    }
    auto a = like.empty_clone();
    a->resize(size_);
    adopt(a);
    return a;
  }
  std::shared_ptr<BasePropertyArray> find(const std::string& name) const {
    for (auto& a : arrays_)
      if (a->name() == name) return a;
    return nullptr;
  }
  /// Put `a` in the place of the array of the same name (which is detached); `a` must have
  /// this container's size. @throws InvalidArgument if there is no array of that name
  void replace(std::shared_ptr<BasePropertyArray> a) {
    for (auto& b : arrays_)
      if (b->name() == a->name()) {
        if (a->size() != size_)
          throw InvalidArgument("property '" + a->name() + "': replacement of another size");
        b->set_attached(false);
        b = std::move(a);
        b->set_attached(true);
        return;
      }
    throw InvalidArgument("property '" + a->name() + "': nothing to replace");
  }
  bool remove(const std::string& name) {
    auto it =
        std::find_if(arrays_.begin(), arrays_.end(), [&](auto& a) { return a->name() == name; });
    if (it == arrays_.end()) return false;
    (*it)->set_attached(false);
    arrays_.erase(it);
    return true;
  }
  std::vector<std::string> names() const {
    std::vector<std::string> n;
    for (auto& a : arrays_) n.push_back(a->name());
    return n;
  }
  const std::vector<std::shared_ptr<BasePropertyArray>>& arrays() const { return arrays_; }
  size_t size() const { return size_; }
  /// Bytes all arrays hold in memory.
  size_t bytes() const {
    size_t b = 0;
    for (auto& a : arrays_) b += a->bytes();
    return b;
  }
  void reserve(size_t n) {
    for (auto& a : arrays_) a->reserve(n);
  }
  void resize(size_t n) {
    for (auto& a : arrays_) a->resize(n);
    size_ = n;
  }
  void push_back() {
    for (auto& a : arrays_) a->push_back();
    ++size_;
  }
  void swap(size_t i0, size_t i1) {
    for (auto& a : arrays_) a->swap(i0, i1);
  }
  void clear() {
    for (auto& a : arrays_) a->set_attached(false);
    arrays_.clear();
    size_ = 0;
  }

 private:
  void adopt(std::shared_ptr<BasePropertyArray> a) {
    a->set_attached(true);
    arrays_.push_back(std::move(a));
  }

  std::vector<std::shared_ptr<BasePropertyArray>> arrays_;
  size_t size_ = 0;
};

}  // namespace meshpipe
