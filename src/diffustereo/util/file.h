// File helpers: reading with clear errors and atomic writes (temp + rename),
// so an interrupted run never leaves a half-written output.
#pragma once

#include <filesystem>
#include <functional>
#include <string>

namespace diffustereo {

namespace fs = std::filesystem;

// Whole file as bytes; throws Error naming the file if it cannot be read.
std::string ReadFile(const fs::path& path);

// Calls `write(tmp_path)`, then renames tmp_path to `path`. The temp file sits
// next to `path` (same file system) and is removed if `write` throws. Creates
// the parent directory.
void WriteFileAtomic(const fs::path& path,
                     const std::function<void(const fs::path& tmp)>& write);

// Atomic write of a byte string.
void WriteFileAtomic(const fs::path& path, const std::string& bytes);

// Creates `dir` if needed and checks a file can be written in it; throws
// Error naming the directory and the reason (permission, read-only file
// system, a file in the way) otherwise. Warns when little space is left.
void RequireWritableDirectory(const fs::path& dir);

// Removes temp files that WriteFileAtomic left under `dir` (recursively)
// when a process was killed mid-write: those whose writer is no longer
// running. Returns how many.
int RemoveStaleTempFiles(const fs::path& dir);

// Throws Error if `path` is not an existing regular file; `what` says what the
// file is for ("camera file", "mask").
void RequireFile(const fs::path& path, const std::string& what);

// Lower-case extension with the dot (".png"), "" if none.
std::string LowerExtension(const fs::path& path);

// Natural order of names: runs of digits compare as numbers ("2" < "10",
// "frame9" < "frame10"), the rest character by character.
bool NaturalLess(const std::string& a, const std::string& b);

}  // namespace diffustereo
