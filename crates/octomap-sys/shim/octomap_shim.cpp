// A thin C ABI over liboctomap 1.9 (OcTree and ColorOcTree), for the Rust crate octomap-sys.
//
// Every function catches C++ exceptions (none may unwind into Rust) and reports failure by a
// null pointer or a zero return value. Trees are opaque handles owned by the caller, released
// with om_tree_free. Buffers returned by the *_buffer writers are malloc'ed and released with
// om_buffer_free.

#include <octomap/ColorOcTree.h>
#include <octomap/OcTree.h>
#include <octomap/octomap.h>

#include <malloc.h>

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>

using octomap::ColorOcTree;
using octomap::OcTree;
using octomap::OcTreeKey;
using octomap::point3d;

struct OmTree {
  OcTree* plain;       // set for a plain OcTree
  ColorOcTree* color;  // set for a ColorOcTree
};

namespace {

// Calls f with the tree as its concrete type (OcTree* or ColorOcTree*).
template <class F>
auto with_tree(const OmTree* h, F f) -> decltype(f(h->plain)) {
  if (h->plain) return f(h->plain);
  return f(h->color);
}

OmTree* wrap(octomap::AbstractOcTree* t) {
  if (!t) return nullptr;
  if (OcTree* p = dynamic_cast<OcTree*>(t)) return new OmTree{p, nullptr};
  if (ColorOcTree* c = dynamic_cast<ColorOcTree*>(t)) return new OmTree{nullptr, c};
  delete t;
  return nullptr;
}

uint8_t* to_buffer(const std::string& s, size_t* len) {
  uint8_t* out = static_cast<uint8_t*>(std::malloc(s.size() == 0 ? 1 : s.size()));
  if (!out) return nullptr;
  std::memcpy(out, s.data(), s.size());
  *len = s.size();
  return out;
}

}  // namespace

extern "C" {

OmTree* om_tree_new(double resolution, int with_color) {
  try {
    if (with_color) return new OmTree{nullptr, new ColorOcTree(resolution)};
    return new OmTree{new OcTree(resolution), nullptr};
  } catch (...) {
    return nullptr;
  }
}

void om_tree_free(OmTree* h) {
  if (!h) return;
  delete h->plain;
  delete h->color;
  delete h;
}

int om_tree_is_color(const OmTree* h) { return h->color != nullptr; }

void om_tree_set_params(OmTree* h, double prob_hit, double prob_miss, double clamp_min,
                        double clamp_max, double occupancy_threshold) {
  with_tree(h, [&](auto* t) {
    t->setProbHit(prob_hit);
    t->setProbMiss(prob_miss);
    t->setClampingThresMin(clamp_min);
    t->setClampingThresMax(clamp_max);
    t->setOccupancyThres(occupancy_threshold);
    return 0;
  });
}

// Log-odds parameters as liboctomap stores them (floats): hit, miss, clamp min, clamp max, threshold.
void om_tree_log_odds_params(const OmTree* h, float* out5) {
  with_tree(h, [&](const auto* t) {
    out5[0] = t->getProbHitLog();
    out5[1] = t->getProbMissLog();
    out5[2] = t->getClampingThresMinLog();
    out5[3] = t->getClampingThresMaxLog();
    out5[4] = t->getOccupancyThresLog();
    return 0;
  });
}

double om_tree_resolution(const OmTree* h) {
  return with_tree(h, [&](const auto* t) { return t->getResolution(); });
}

int om_tree_insert_point_cloud(OmTree* h, const float* xyz, size_t n, float ox, float oy, float oz,
                               double max_range, int lazy_eval, int discretize) {
  try {
    octomap::Pointcloud cloud;
    cloud.reserve(n);
    for (size_t i = 0; i < n; ++i) cloud.push_back(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2]);
    with_tree(h, [&](auto* t) {
      t->insertPointCloud(cloud, point3d(ox, oy, oz), max_range, lazy_eval != 0, discretize != 0);
      return 0;
    });
    return 1;
  } catch (...) {
    return 0;
  }
}

int om_tree_update_node(OmTree* h, double x, double y, double z, int occupied) {
  return with_tree(h, [&](auto* t) {
    return t->updateNode(x, y, z, occupied != 0) != nullptr ? 1 : 0;
  });
}

int om_tree_search(const OmTree* h, double x, double y, double z, float* log_odds) {
  return with_tree(h, [&](const auto* t) {
    auto* n = t->search(x, y, z);
    if (!n) return 0;
    *log_odds = n->getLogOdds();
    return 1;
  });
}

size_t om_tree_size(const OmTree* h) {
  return with_tree(h, [&](const auto* t) { return t->size(); });
}

size_t om_tree_num_leaves(const OmTree* h) {
  return with_tree(h, [&](const auto* t) { return t->getNumLeafNodes(); });
}

size_t om_tree_memory_usage(const OmTree* h) {
  return with_tree(h, [&](const auto* t) { return t->memoryUsage(); });
}

size_t om_tree_memory_usage_node(const OmTree* h) {
  return with_tree(h, [&](const auto* t) { return t->memoryUsageNode(); });
}

void om_tree_prune(OmTree* h) {
  with_tree(h, [&](auto* t) {
    t->prune();
    return 0;
  });
}

void om_tree_to_max_likelihood(OmTree* h) {
  with_tree(h, [&](auto* t) {
    t->toMaxLikelihood();
    return 0;
  });
}

void om_tree_update_inner_occupancy(OmTree* h) {
  with_tree(h, [&](auto* t) {
    t->updateInnerOccupancy();
    return 0;
  });
}

// Leaves in liboctomap's leaf-iterator order. keys: 3 per leaf (the iterator's key, i.e. the
// cell centre key at the leaf depth), depths, log-odds and (colour trees only, may be null)
// rgb: 3 per leaf. Writes at most `capacity` leaves and returns the total number of leaves.
size_t om_tree_leaves(const OmTree* h, uint16_t* keys, uint8_t* depths, float* log_odds,
                      uint8_t* rgb, size_t capacity) {
  size_t i = 0;
  if (h->plain) {
    for (auto it = h->plain->begin_leafs(), end = h->plain->end_leafs(); it != end; ++it, ++i) {
      if (i >= capacity) continue;
      OcTreeKey k = it.getKey();
      keys[3 * i] = k[0];
      keys[3 * i + 1] = k[1];
      keys[3 * i + 2] = k[2];
      depths[i] = static_cast<uint8_t>(it.getDepth());
      log_odds[i] = it->getLogOdds();
    }
  } else {
    for (auto it = h->color->begin_leafs(), end = h->color->end_leafs(); it != end; ++it, ++i) {
      if (i >= capacity) continue;
      OcTreeKey k = it.getKey();
      keys[3 * i] = k[0];
      keys[3 * i + 1] = k[1];
      keys[3 * i + 2] = k[2];
      depths[i] = static_cast<uint8_t>(it.getDepth());
      log_odds[i] = it->getLogOdds();
      if (rgb) {
        auto c = it->getColor();
        rgb[3 * i] = c.r;
        rgb[3 * i + 1] = c.g;
        rgb[3 * i + 2] = c.b;
      }
    }
  }
  return i;
}

void om_tree_metric_bounds(const OmTree* h, double* min3, double* max3) {
  with_tree(h, [&](const auto* t) {
    t->getMetricMin(min3[0], min3[1], min3[2]);
    t->getMetricMax(max3[0], max3[1], max3[2]);
    return 0;
  });
}

// castRay: returns 1 when an occupied cell was hit; `end` receives the centre of the last cell.
int om_tree_cast_ray(const OmTree* h, const float* origin3, const float* direction3,
                     int ignore_unknown, double max_range, float* end3) {
  return with_tree(h, [&](const auto* t) {
    point3d end;
    bool hit = t->castRay(point3d(origin3[0], origin3[1], origin3[2]),
                          point3d(direction3[0], direction3[1], direction3[2]), end,
                          ignore_unknown != 0, max_range);
    end3[0] = end.x();
    end3[1] = end.y();
    end3[2] = end.z();
    return hit ? 1 : 0;
  });
}

// Colour (ColorOcTree only; return 0 for plain trees or cells that do not exist).
int om_tree_integrate_color(OmTree* h, double x, double y, double z, uint8_t r, uint8_t g,
                            uint8_t b) {
  if (!h->color) return 0;
  OcTreeKey key;
  if (!h->color->coordToKeyChecked(point3d(x, y, z), key)) return 0;
  return h->color->integrateNodeColor(key, r, g, b) != nullptr ? 1 : 0;
}

int om_tree_set_color(OmTree* h, double x, double y, double z, uint8_t r, uint8_t g, uint8_t b) {
  if (!h->color) return 0;
  OcTreeKey key;
  if (!h->color->coordToKeyChecked(point3d(x, y, z), key)) return 0;
  return h->color->setNodeColor(key, r, g, b) != nullptr ? 1 : 0;
}

// ---- file IO --------------------------------------------------------------------------------

// .bt through the non-const writeBinary (converts the tree to max-likelihood and prunes it).
uint8_t* om_tree_write_binary_buffer(OmTree* h, size_t* len) {
  try {
    std::ostringstream s(std::ios_base::binary);
    bool ok = with_tree(h, [&](auto* t) { return t->writeBinary(s); });
    if (!ok) return nullptr;
    return to_buffer(s.str(), len);
  } catch (...) {
    return nullptr;
  }
}

// .ot (full data, AbstractOcTree::write).
uint8_t* om_tree_write_buffer(const OmTree* h, size_t* len) {
  try {
    std::ostringstream s(std::ios_base::binary);
    bool ok = with_tree(h, [&](const auto* t) { return t->write(s); });
    if (!ok) return nullptr;
    return to_buffer(s.str(), len);
  } catch (...) {
    return nullptr;
  }
}

void om_buffer_free(uint8_t* buffer) { std::free(buffer); }

// Bytes currently allocated from glibc's malloc by the whole process: arena chunks in use plus
// mmap'ed large blocks (mallinfo2 uordblks + hblkhd), to measure what a tree really costs
// including allocator overhead.
size_t om_heap_in_use(void) {
  struct mallinfo2 m = mallinfo2();
  return m.uordblks + m.hblkhd;
}

// Reads a .bt from memory into a new plain OcTree (null on failure).
OmTree* om_tree_read_binary_buffer(const uint8_t* data, size_t len) {
  try {
    std::istringstream s(std::string(reinterpret_cast<const char*>(data), len),
                         std::ios_base::binary);
    OcTree* t = new OcTree(0.1);
    if (!t->readBinary(s)) {
      delete t;
      return nullptr;
    }
    return new OmTree{t, nullptr};
  } catch (...) {
    return nullptr;
  }
}

// Reads a .ot from memory (OcTree or ColorOcTree; null on failure or another tree type).
OmTree* om_tree_read_buffer(const uint8_t* data, size_t len) {
  try {
    std::istringstream s(std::string(reinterpret_cast<const char*>(data), len),
                         std::ios_base::binary);
    return wrap(octomap::AbstractOcTree::read(s));
  } catch (...) {
    return nullptr;
  }
}

int om_tree_write_binary_file(OmTree* h, const char* path) {
  try {
    return with_tree(h, [&](auto* t) { return t->writeBinary(std::string(path)); }) ? 1 : 0;
  } catch (...) {
    return 0;
  }
}

int om_tree_write_file(const OmTree* h, const char* path) {
  try {
    return with_tree(h, [&](const auto* t) { return t->write(std::string(path)); }) ? 1 : 0;
  } catch (...) {
    return 0;
  }
}

OmTree* om_tree_read_binary_file(const char* path) {
  try {
    OcTree* t = new OcTree(0.1);
    if (!t->readBinary(std::string(path))) {
      delete t;
      return nullptr;
    }
    return new OmTree{t, nullptr};
  } catch (...) {
    return nullptr;
  }
}

OmTree* om_tree_read_file(const char* path) {
  try {
    return wrap(octomap::AbstractOcTree::read(std::string(path)));
  } catch (...) {
    return nullptr;
  }
}

}  // extern "C"
