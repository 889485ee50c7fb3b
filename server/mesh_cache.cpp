#include "server/mesh_cache.h"

#include "proto/wire.h"
#include "server/status.h"

namespace isoslice::server {

std::shared_ptr<const TriangleMesh> MeshCache::find(const std::string& id) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = index_.find(id);
  if (it == index_.end()) return nullptr;
  lru_.splice(lru_.begin(), lru_, it->second);
  return it->second->mesh;
}

MeshCache::Inserted MeshCache::insert(const std::string& id,
                                      std::shared_ptr<const TriangleMesh> mesh) {
  const size_t size = wire::mesh_bytes(*mesh);
  std::lock_guard<std::mutex> lock(mutex_);
  if (auto it = index_.find(id); it != index_.end()) {
    lru_.splice(lru_.begin(), lru_, it->second);
    return {true, it->second->bytes};
  }
  if (size > capacity_)
    throw StatusError(grpc::StatusCode::RESOURCE_EXHAUSTED,
                      "mesh of " + std::to_string(size) + " bytes does not fit the mesh cache (" +
                          std::to_string(capacity_) + " bytes, --mesh_cache_bytes)");
  while (bytes_ + size > capacity_ && !lru_.empty()) {
    bytes_ -= lru_.back().bytes;
    index_.erase(lru_.back().id);
    lru_.pop_back();
  }
  lru_.push_front({id, std::move(mesh), size});
  index_[id] = lru_.begin();
  bytes_ += size;
  return {false, size};
}

size_t MeshCache::bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return bytes_;
}

size_t MeshCache::entries() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return lru_.size();
}

}  // namespace isoslice::server
