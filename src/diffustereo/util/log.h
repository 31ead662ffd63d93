// Minimal leveled logging to stderr (progress and warnings for the CLI).
#pragma once

#include <fmt/format.h>

#include <string>

namespace diffustereo {

enum class LogLevel { kDebug = 0, kInfo = 1, kWarning = 2, kError = 3 };

void SetLogLevel(LogLevel level);
LogLevel GetLogLevel();
void LogLine(LogLevel level, const std::string& message);

template <typename... Args>
void LogInfo(fmt::format_string<Args...> f, Args&&... args) {
  if (GetLogLevel() <= LogLevel::kInfo)
    LogLine(LogLevel::kInfo, fmt::format(f, std::forward<Args>(args)...));
}
template <typename... Args>
void LogWarning(fmt::format_string<Args...> f, Args&&... args) {
  if (GetLogLevel() <= LogLevel::kWarning)
    LogLine(LogLevel::kWarning, fmt::format(f, std::forward<Args>(args)...));
}

}  // namespace diffustereo
