// SPDX-License-Identifier: BSD-3-Clause
// ROS 2 bags of the sqlite3 storage (rosbag2's default before Iron): tables topics(id, name, type,
// serialization_format, ...) and messages(id, topic_id, timestamp [ns], data [CDR]). A bag is a folder of
// <name>_<n>.db3 files split by time (and metadata.yaml, which is not needed), or one .db3 file.
#include <pcl_hfl/bags/bag_reader.h>

#include <algorithm>
#include <filesystem>
#include <map>
#include <memory>

#include <sqlite3.h>

#include <pcl_hfl/exceptions.h>

#include "io/reader_guard.h"

namespace pcl_hfl {
namespace bags {
namespace {

namespace fs = std::filesystem;

class Statement {
 public:
  Statement(sqlite3* db, const std::string& sql, const std::string& file) : db_(db), file_(file) {
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt_, nullptr) != SQLITE_OK) fail();
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;

  /** true while there is a row. */
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail();
  }
  void bind(int i, std::int64_t v) { sqlite3_bind_int64(stmt_, i, v); }
  std::int64_t integer(int col) const { return sqlite3_column_int64(stmt_, col); }
  std::string text(int col) const {
    const unsigned char* t = sqlite3_column_text(stmt_, col);
    return t ? reinterpret_cast<const char*>(t) : "";
  }
  const std::uint8_t* blob(int col, std::size_t* size) const {
    const void* b = sqlite3_column_blob(stmt_, col);
    *size = static_cast<std::size_t>(sqlite3_column_bytes(stmt_, col));
    return static_cast<const std::uint8_t*>(b);
  }

  [[noreturn]] void fail() const {
    throw FormatError("'" + file_ + "' is not a readable ROS 2 bag (sqlite: " + io::clipped(sqlite3_errmsg(db_), 80) + ")");
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
  const std::string& file_;
};

struct CloseDb {
  void operator()(sqlite3* db) const { sqlite3_close(db); }
};

struct Db {
  std::string file;
  std::unique_ptr<sqlite3, CloseDb> handle;
  std::map<std::string, std::int64_t> topic_ids;  ///< this file's id of each topic
};

// rosbag2 numbers its files <name>_0.db3, <name>_1.db3, ...: in that order (_10 after _9).
bool fileOrder(const std::string& a, const std::string& b) {
  return a.size() != b.size() ? a.size() < b.size() : a < b;
}

class Ros2Bag : public BagReader {
 public:
  explicit Ros2Bag(const std::string& path) : BagReader(path) {
    std::vector<std::string> files;
    std::error_code ec;
    bool mcap = false;
    if (fs::is_directory(path, ec)) {
      for (const auto& e : fs::directory_iterator(path, ec)) {
        if (e.path().extension() == ".db3") files.push_back(e.path().string());
        mcap = mcap || e.path().extension() == ".mcap";
      }
      if (ec) throw IOError("cannot list '" + path + "': " + ec.message());
      if (files.empty())
        throw FormatError("'" + path + "' holds no .db3 file" +
                          (mcap ? std::string(": MCAP is not read, convert it with `ros2 bag convert` to the sqlite3 "
                                              "storage (docs/rosbags.md)")
                                : std::string(" (a ROS 2 bag of the sqlite3 storage)")));
      std::sort(files.begin(), files.end(), fileOrder);
    } else {
      files.push_back(path);
    }
    std::map<std::string, TopicInfo> topics;
    for (const auto& f : files) {
      dbs_.emplace_back();
      Db& db = dbs_.back();
      db.file = f;
      sqlite3* handle = nullptr;
      const int rc = sqlite3_open_v2(f.c_str(), &handle, SQLITE_OPEN_READONLY, nullptr);
      db.handle.reset(handle);
      if (rc != SQLITE_OK)
        throw IOError("cannot open '" + f + "': " + (handle ? sqlite3_errmsg(handle) : "out of memory"));
      Statement t(db.handle.get(), "SELECT id, name, type, serialization_format FROM topics", db.file);
      while (t.step()) {
        TopicInfo& info = topics[t.text(1)];
        info.name = t.text(1);
        info.type = normalizeMessageType(t.text(2));
        formats_[info.name] = t.text(3);
        db.topic_ids[info.name] = t.integer(0);
      }
      Statement counts(db.handle.get(), "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP BY topic_id",
                       db.file);
      while (counts.step())
        for (const auto& [name, id] : db.topic_ids)
          if (id == counts.integer(0)) {
            topics[name].messages += static_cast<std::uint64_t>(counts.integer(1));
            first_ = any_ ? std::min(first_, counts.integer(2)) : counts.integer(2);
            last_ = any_ ? std::max(last_, counts.integer(3)) : counts.integer(3);
            any_ = true;
          }
    }
    for (auto& [name, t] : topics) topics_.push_back(t);
  }

  std::vector<TopicInfo> getTopics() const override { return topics_; }
  void getTimeRange(std::int64_t* first, std::int64_t* last) const override {
    *first = first_;
    *last = last_;
  }

  void readMessages(const std::vector<std::string>& topics, const Visitor& visit, std::int64_t begin_ns,
                    std::int64_t end_ns) override {
    for (const auto& name : topics) {
      const auto f = formats_.find(name);
      if (f != formats_.end() && f->second != "cdr")
        throw FormatError("topic " + io::clipped(name, 60) + " of '" + getPath() + "' is serialised as '" +
                          io::clipped(f->second, 20) + "', not cdr");
    }
    std::map<std::string, std::string> types;
    for (const auto& t : topics_) types[t.name] = t.type;
    for (auto& db : dbs_) {
      std::map<std::int64_t, const std::string*> wanted;
      std::string ids;
      for (const auto& name : topics) {
        const auto id = db.topic_ids.find(name);
        if (id == db.topic_ids.end()) continue;
        wanted[id->second] = &id->first;
        ids += (ids.empty() ? "" : ",") + std::to_string(id->second);
      }
      if (wanted.empty()) continue;
      Statement m(db.handle.get(),
                  "SELECT topic_id, timestamp, data FROM messages WHERE topic_id IN (" + ids +
                      ") AND timestamp >= ?1 AND timestamp <= ?2 ORDER BY timestamp, id",
                  db.file);
      m.bind(1, begin_ns);
      m.bind(2, end_ns);
      while (m.step()) {
        const std::string* topic = wanted.at(m.integer(0));
        BagMessage msg;
        msg.topic = topic;
        msg.type = &types[*topic];
        msg.time_ns = m.integer(1);
        msg.data = m.blob(2, &msg.size);
        msg.serialization = Serialization::kCdr;
        visit(msg);
      }
    }
  }

 private:
  std::vector<Db> dbs_;
  std::vector<TopicInfo> topics_;
  std::map<std::string, std::string> formats_;
  std::int64_t first_ = 0, last_ = 0;
  bool any_ = false;
};

}  // namespace

BagReader::Ptr openRos2Bag(const std::string& path) { return std::make_unique<Ros2Bag>(path); }

}  // namespace bags
}  // namespace pcl_hfl
