// An HDF5 identifier that is always closed, and whose close is checked.
#pragma once

#include <hdf5.h>

#include <stdexcept>
#include <string>
#include <utility>

namespace silodem {

// HDF5 reports a write it could not finish (a full disk, a file grown past a limit) when it
// flushes its caches: at the close of the dataset or the file, not at H5Dwrite. So a write is
// only known to be whole once every close has returned success: `close()` throws otherwise.
// An identifier still open when an exception unwinds is closed quietly by the destructor; left
// open, HDF5's own shutdown at exit would crash on it.
class H5Id {
 public:
  using Closer = herr_t (*)(hid_t);
  // Throws std::runtime_error("<what> failed") when `id` is not valid.
  H5Id(hid_t id, Closer closer, std::string what)
      : id_(id), closer_(closer), what_(std::move(what)) {
    if (id_ < 0) throw std::runtime_error(what_ + " failed");
  }
  H5Id(const H5Id&) = delete;
  H5Id& operator=(const H5Id&) = delete;
  ~H5Id() {
    if (id_ >= 0) closer_(id_);
  }
  operator hid_t() const { return id_; }
  // Closes now; throws std::runtime_error("<what>: closing failed") if HDF5 could not finish.
  void close() {
    if (id_ < 0) return;
    const herr_t e = closer_(id_);
    id_ = -1;
    if (e < 0) throw std::runtime_error(what_ + ": closing failed (data not written)");
  }

 private:
  hid_t id_;
  Closer closer_;
  std::string what_;
};

// One dataset of `rows` x `cols` elements of `type` (cols = 1: one-dimensional) at `where`,
// written and closed, each step checked. Errors name the dataset; the caller adds the file.
inline void write_h5_dataset(hid_t where, const std::string& name, hid_t type, const void* data,
                             hsize_t rows, hsize_t cols = 1) {
  const hsize_t dims[2] = {rows, cols};
  const std::string what = "dataset " + name;
  H5Id space(H5Screate_simple(cols > 1 ? 2 : 1, dims, nullptr), H5Sclose, what);
  H5Id d(H5Dcreate2(where, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT),
         H5Dclose, what);
  if (rows > 0 && H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0)
    throw std::runtime_error(what + ": writing failed");
  d.close();
  space.close();
}

}  // namespace silodem
