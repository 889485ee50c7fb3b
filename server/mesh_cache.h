// The UploadMesh cache: meshes by content hash, least recently used first
// out when the byte cap is reached.
#pragma once

#include <cstddef>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

#include "core/mesh.h"

namespace isoslice::server {

class MeshCache {
 public:
  /// `capacity` in bytes of mesh payload (wire::mesh_bytes); 0 disables caching.
  explicit MeshCache(size_t capacity) : capacity_(capacity) {}

  /// The mesh with this id, marked as most recently used, or nullptr. The
  /// pointer keeps the mesh alive for a running job even if it is evicted.
  std::shared_ptr<const TriangleMesh> find(const std::string& id);

  struct Inserted {
    bool already_cached = false;
    size_t bytes = 0;  ///< The mesh's payload.
  };
  /// Stores the mesh under `id` (its content hash), evicting the least
  /// recently used meshes until it fits. Throws StatusError
  /// (RESOURCE_EXHAUSTED) if the mesh alone is larger than the capacity.
  Inserted insert(const std::string& id, std::shared_ptr<const TriangleMesh> mesh);

  size_t bytes() const;
  size_t entries() const;
  size_t capacity() const { return capacity_; }

 private:
  struct Entry {
    std::string id;
    std::shared_ptr<const TriangleMesh> mesh;
    size_t bytes = 0;
  };
  const size_t capacity_;
  mutable std::mutex mutex_;
  std::list<Entry> lru_;  // front: most recently used
  std::unordered_map<std::string, std::list<Entry>::iterator> index_;
  size_t bytes_ = 0;
};

}  // namespace isoslice::server
