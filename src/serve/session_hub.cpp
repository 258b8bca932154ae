#include "src/serve/session_hub.h"

#include <fmt/format.h>

#include <algorithm>
#include <random>
#include <set>
#include <system_error>

namespace ms::serve {
namespace {

// 16 hex digits from the system's entropy: ids a client cannot guess from another's.
std::string new_session_id() {
  static std::mutex mutex;
  static std::random_device device;
  const std::lock_guard<std::mutex> lock(mutex);
  const uint64_t bits = (static_cast<uint64_t>(device()) << 32) ^ device();
  return fmt::format("{:016x}", bits);
}

}  // namespace

SessionHub::SessionHub(pipeline::TextToMotion& generator, HubOptions options)
    : generator_(generator), options_(std::move(options)) {
  sessions_[kDefaultSession] = make_session(kDefaultSession);
  retire({});  // folders left by earlier runs count as ended sessions
  engine_ = std::thread([this] { run(); });
}

SessionHub::~SessionHub() {
  stop();
  engine_.join();
  for (auto& [id, session] : sessions_) session->end();
}

std::shared_ptr<StudioSession> SessionHub::make_session(const std::string& id) {
  // The default session's folder is this run's own: a restart never writes over the last.
  const std::string folder = id == kDefaultSession ? "default-" + new_session_id() : id;
  return std::make_shared<StudioSession>(id, generator_, options_.studio, options_.sessions_dir / folder,
                                         [this] { wake(); });
}

std::variant<std::shared_ptr<StudioSession>, Refusal> SessionHub::open() {
  const std::lock_guard<std::mutex> lock(mutex_);
  if (stopping_) return Refusal{503, "the server is shutting down"};
  if (static_cast<int64_t>(sessions_.size()) - 1 >= options_.max_sessions)
    return Refusal{503, fmt::format("{} sessions are open, the most this server allows; close one (DELETE "
                                    "/api/sessions/ID) or wait for an idle one to expire",
                                    options_.max_sessions)};
  std::string id = new_session_id();
  while (sessions_.count(id)) id = new_session_id();
  return sessions_[id] = make_session(id);
}

std::shared_ptr<StudioSession> SessionHub::find(const std::string& id) const {
  const std::lock_guard<std::mutex> lock(mutex_);
  const auto it = sessions_.find(id);
  return it == sessions_.end() ? nullptr : it->second;
}

bool SessionHub::close(const std::string& id) {
  std::shared_ptr<StudioSession> session;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    const auto it = sessions_.find(id);
    if (it == sessions_.end() || id == kDefaultSession) return false;
    session = it->second;
    sessions_.erase(it);
  }
  retire({session});
  return true;
}

int64_t SessionHub::open_sessions() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return static_cast<int64_t>(sessions_.size()) - 1;
}

void SessionHub::stop() {
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  work_.notify_all();
  std::vector<std::shared_ptr<StudioSession>> open;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    for (auto& [id, session] : sessions_) open.push_back(session);
  }
  for (auto& session : open) session->end();  // readers wake and end
}

bool SessionHub::stopping() const {
  const std::lock_guard<std::mutex> lock(mutex_);
  return stopping_;
}

void SessionHub::wake() {
  // Under the mutex: the engine cannot miss it between looking for work and waiting.
  const std::lock_guard<std::mutex> lock(mutex_);
  work_.notify_all();
}

void SessionHub::retire(const std::vector<std::shared_ptr<StudioSession>>& ended_sessions) {
  for (const auto& session : ended_sessions) session->end();
  std::vector<std::pair<std::filesystem::file_time_type, std::filesystem::path>> ended;
  std::error_code ec;
  {
    const std::lock_guard<std::mutex> lock(mutex_);
    std::set<std::filesystem::path> live;
    for (const auto& [id, open] : sessions_) live.insert(open->dir());
    for (const auto& entry : std::filesystem::directory_iterator(options_.sessions_dir, ec)) {
      if (!entry.is_directory(ec) || live.count(entry.path())) continue;
      ended.emplace_back(entry.last_write_time(ec), entry.path());
    }
  }
  if (static_cast<int64_t>(ended.size()) <= options_.keep_sessions) return;
  std::sort(ended.begin(), ended.end());
  for (size_t i = 0; i + options_.keep_sessions < ended.size(); ++i) std::filesystem::remove_all(ended[i].second, ec);
}

void SessionHub::run() {
  const auto idle = std::chrono::duration_cast<StudioSession::Clock::duration>(
      std::chrono::duration<double>(options_.idle_seconds));
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stopping_) {
    const auto now = StudioSession::Clock::now();
    std::shared_ptr<StudioSession> first;
    std::optional<StudioSession::Clock::time_point> first_due, next_expiry;
    std::vector<std::shared_ptr<StudioSession>> expired;
    for (auto it = sessions_.begin(); it != sessions_.end();) {
      const std::shared_ptr<StudioSession>& session = it->second;
      if (it->first != kDefaultSession) {
        const auto expires = session->last_active() + idle;
        if (expires <= now) {
          expired.push_back(session);
          it = sessions_.erase(it);
          continue;
        }
        if (!next_expiry || expires < *next_expiry) next_expiry = expires;
      }
      if (const auto due = session->due(); due && (!first_due || *due < *first_due)) first_due = due, first = session;
      ++it;
    }
    if (!expired.empty()) {
      lock.unlock();
      retire(expired);
      lock.lock();
      continue;
    }
    if (first && *first_due <= now) {
      lock.unlock();
      first->generate_next();
      lock.lock();
      continue;
    }
    std::optional<StudioSession::Clock::time_point> wake_at = first_due;
    if (next_expiry && (!wake_at || *next_expiry < *wake_at)) wake_at = next_expiry;
    if (wake_at) work_.wait_until(lock, *wake_at);
    else work_.wait(lock);
  }
}

}  // namespace ms::serve
