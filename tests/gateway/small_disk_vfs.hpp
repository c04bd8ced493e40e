#pragma once
// SmallDisk: a fake disk for the journal's tests, as an SQLite VFS around the default one. The
// files are real (on the test's temp dir); the disk is not: it holds `free_bytes` more bytes,
// a write that would make a file larger takes them, and one that finds too few fails as
// write(2) does with ENOSPC on a full disk (SQLITE_FULL, "database or disk is full"). A write
// within a file's present size, as a WAL's reuse after a checkpoint, needs none. Truncation gives
// bytes back. SqliteJobStore::Options{.vfs = disk.name(), .free_bytes = disk.free_fn()}.
//
// One SmallDisk at a time per name; test thread only (SQLite calls it on the caller's thread).

#include <sqlite3.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>

namespace braccio::gateway::test_support {

class SmallDisk {
 public:
  explicit SmallDisk(std::uint64_t free_bytes, std::string name = "braccio-small-disk")
      : name_(std::move(name)) {
    free_ = free_bytes;
    real_ = sqlite3_vfs_find(nullptr);
    vfs_ = *real_;
    vfs_.zName = name_.c_str();
    vfs_.szOsFile = static_cast<int>(sizeof(File)) + real_->szOsFile;
    vfs_.pAppData = this;
    vfs_.xOpen = &SmallDisk::open;
    if (sqlite3_vfs_register(&vfs_, 0) != SQLITE_OK) throw std::runtime_error("vfs register");
  }
  ~SmallDisk() { sqlite3_vfs_unregister(&vfs_); }
  SmallDisk(const SmallDisk&) = delete;
  SmallDisk& operator=(const SmallDisk&) = delete;

  const std::string& name() const { return name_; }
  std::uint64_t free_bytes() const { return free_; }
  /// Another program filled the disk (or freed it).
  void set_free_bytes(std::uint64_t n) { free_ = n; }
  std::function<std::uint64_t()> free_fn() const {
    return [this] { return free_.load(); };
  }
  int full_writes() const { return full_writes_; }

 private:
  struct File {
    sqlite3_file base;
    SmallDisk* disk;
    sqlite3_file* real;  // right after this struct, in the same allocation
  };
  static File* as(sqlite3_file* f) { return reinterpret_cast<File*>(f); }

  static int open(sqlite3_vfs* vfs, const char* name, sqlite3_file* file, int flags, int* out) {
    auto* disk = static_cast<SmallDisk*>(vfs->pAppData);
    File* f = as(file);
    f->disk = disk;
    f->real = reinterpret_cast<sqlite3_file*>(f + 1);
    const int rc = disk->real_->xOpen(disk->real_, name, f->real, flags, out);
    if (rc != SQLITE_OK || f->real->pMethods == nullptr) {
      f->base.pMethods = nullptr;
      return rc;
    }
    disk->methods_ = *f->real->pMethods;
    disk->methods_.xClose = [](sqlite3_file* p) {
      return as(p)->real->pMethods->xClose(as(p)->real);
    };
    disk->methods_.xWrite = [](sqlite3_file* p, const void* data, int n, sqlite3_int64 at) {
      File* self = as(p);
      sqlite3_int64 size = 0;
      self->real->pMethods->xFileSize(self->real, &size);
      const sqlite3_int64 end = at + n;
      if (end > size) {
        const auto grow = static_cast<std::uint64_t>(end - size);
        if (grow > self->disk->free_) {
          ++self->disk->full_writes_;
          return SQLITE_FULL;
        }
        self->disk->free_ -= grow;
      }
      return self->real->pMethods->xWrite(self->real, data, n, at);
    };
    disk->methods_.xTruncate = [](sqlite3_file* p, sqlite3_int64 to) {
      File* self = as(p);
      sqlite3_int64 size = 0;
      self->real->pMethods->xFileSize(self->real, &size);
      const int r = self->real->pMethods->xTruncate(self->real, to);
      if (r == SQLITE_OK && to < size) self->disk->free_ += static_cast<std::uint64_t>(size - to);
      return r;
    };
    // Everything else goes straight to the real file.
    disk->methods_.xRead = [](sqlite3_file* p, void* d, int n, sqlite3_int64 at) {
      return as(p)->real->pMethods->xRead(as(p)->real, d, n, at);
    };
    disk->methods_.xSync = [](sqlite3_file* p, int fl) {
      return as(p)->real->pMethods->xSync(as(p)->real, fl);
    };
    disk->methods_.xFileSize = [](sqlite3_file* p, sqlite3_int64* s) {
      return as(p)->real->pMethods->xFileSize(as(p)->real, s);
    };
    disk->methods_.xLock = [](sqlite3_file* p, int l) {
      return as(p)->real->pMethods->xLock(as(p)->real, l);
    };
    disk->methods_.xUnlock = [](sqlite3_file* p, int l) {
      return as(p)->real->pMethods->xUnlock(as(p)->real, l);
    };
    disk->methods_.xCheckReservedLock = [](sqlite3_file* p, int* r) {
      return as(p)->real->pMethods->xCheckReservedLock(as(p)->real, r);
    };
    disk->methods_.xFileControl = [](sqlite3_file* p, int op, void* a) {
      return as(p)->real->pMethods->xFileControl(as(p)->real, op, a);
    };
    disk->methods_.xSectorSize = [](sqlite3_file* p) {
      return as(p)->real->pMethods->xSectorSize(as(p)->real);
    };
    disk->methods_.xDeviceCharacteristics = [](sqlite3_file* p) {
      return as(p)->real->pMethods->xDeviceCharacteristics(as(p)->real);
    };
    disk->methods_.xShmMap = [](sqlite3_file* p, int i, int sz, int ext, void volatile** m) {
      return as(p)->real->pMethods->xShmMap(as(p)->real, i, sz, ext, m);
    };
    disk->methods_.xShmLock = [](sqlite3_file* p, int off, int n, int fl) {
      return as(p)->real->pMethods->xShmLock(as(p)->real, off, n, fl);
    };
    disk->methods_.xShmBarrier = [](sqlite3_file* p) {
      as(p)->real->pMethods->xShmBarrier(as(p)->real);
    };
    disk->methods_.xShmUnmap = [](sqlite3_file* p, int del) {
      return as(p)->real->pMethods->xShmUnmap(as(p)->real, del);
    };
    // No memory-mapped I/O (version 3): every read and write comes through here.
    disk->methods_.iVersion = 2;
    disk->methods_.xFetch = nullptr;
    disk->methods_.xUnfetch = nullptr;
    f->base.pMethods = &disk->methods_;
    return SQLITE_OK;
  }

  std::string name_;
  std::atomic<std::uint64_t> free_{0};
  std::atomic<int> full_writes_{0};
  sqlite3_vfs* real_ = nullptr;
  sqlite3_vfs vfs_{};
  sqlite3_io_methods methods_{};
};

}  // namespace braccio::gateway::test_support
