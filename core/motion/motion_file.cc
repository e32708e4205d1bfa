#include "core/motion/motion_file.h"

#include <algorithm>
#include <filesystem>
#include <set>

#include "core/common/file_util.h"
#include "core/common/text_scanner.h"
#include "core/motion/asf_amc.h"
#include "core/motion/bvh.h"
#include "core/motion/reader.h"

namespace fs = std::filesystem;

namespace natmo {
namespace {

std::string Extension(const std::string& path) { return ToLower(fs::path(path).extension().string()); }

Result<std::string> FindAsfBeside(const std::string& amc_path) {
  const fs::path dir = fs::path(amc_path).parent_path().empty() ? fs::path(".") : fs::path(amc_path).parent_path();
  std::vector<std::string> found;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.is_regular_file() && ToLower(e.path().extension().string()) == ".asf") found.push_back(e.path().string());
  if (ec) return Unavailable(dir.string() + ": " + ec.message());
  if (found.empty()) return NotFound(amc_path + ": no .asf skeleton in " + dir.string() + " (give one with --asf)");
  if (found.size() > 1) {
    std::sort(found.begin(), found.end());
    return InvalidArgument(amc_path + ": several .asf files in " + dir.string() + " (" + found[0] + ", " + found[1] +
                           ", ...); choose one with --asf");
  }
  return found[0];
}

}  // namespace

bool IsMotionFile(const std::string& path) { return ReaderForPath(path) != nullptr; }

Result<Motion> ParseMotionBytes(std::string_view format, std::string_view bytes, const ReadOptions& options,
                                const std::string& source) {
  const MotionReader* reader = format.empty() ? ReaderForPath(source) : ReaderForFormat(format);
  if (!reader)
    return InvalidArgument(source + ": " +
                           (format.empty() ? "no format given and the name has no extension natmo reads"
                                           : "unknown motion format '" + std::string(format) + "'") +
                           " (formats: " + ReaderFormats() + ")");
  return reader->Read(bytes, options, source);
}

namespace {

// A file on disk: its reader, its bytes and the read options (for .amc, the skeleton's text
// it needs, which `asf_text` holds).
struct FileToRead {
  const MotionReader* reader = nullptr;
  std::string bytes;
  std::string asf_text;
  ReadOptions options;
};

Result<FileToRead> OpenMotionFile(const std::string& path, const MotionFileOptions& options) {
  FileToRead f;
  f.reader = ReaderForPath(path);
  if (!f.reader)
    return InvalidArgument(path + ": unknown motion file type '" + Extension(path) + "' (natmo reads " +
                           ReaderExtensions() + ")");
  f.options.amc_frame_rate = options.amc_frame_rate;
  f.options.animation = options.animation;
  f.options.sample_rate = options.sample_rate;
  f.options.base_directory = fs::path(path).parent_path().empty() ? "." : fs::path(path).parent_path().string();
  if (f.reader->format() == "amc") {
    std::string asf = options.asf_path;
    if (asf.empty()) {
      NATMO_ASSIGN_OR_RETURN(asf, FindAsfBeside(path));
    }
    NATMO_ASSIGN_OR_RETURN(f.asf_text, ReadFile(asf, options.max_bytes));
    // An ASF's errors name the ASF file.
    NATMO_RETURN_IF_ERROR(ParseAsf(f.asf_text, asf).status());
  }
  NATMO_ASSIGN_OR_RETURN(f.bytes, ReadFile(path, options.max_bytes));
  return f;
}

}  // namespace

Result<Motion> LoadMotionFile(const std::string& path, const MotionFileOptions& options) {
  NATMO_ASSIGN_OR_RETURN(FileToRead f, OpenMotionFile(path, options));
  f.options.asf_text = f.asf_text;
  return f.reader->Read(f.bytes, f.options, path);
}

Result<std::vector<AnimationInfo>> ListAnimations(const std::string& path, const MotionFileOptions& options) {
  NATMO_ASSIGN_OR_RETURN(FileToRead f, OpenMotionFile(path, options));
  f.options.asf_text = f.asf_text;
  return f.reader->Animations(f.bytes, f.options, path);
}

Result<std::vector<std::string>> FindMotionFiles(const std::vector<std::string>& paths) {
  // Each root's files sorted, the roots in the order given: the order (which training
  // follows) is then the same wherever the roots lie. Sorted across roots, a copy of the
  // same data under another path trained another model.
  std::vector<std::string> out;
  std::set<std::string> seen;
  for (const auto& p : paths) {
    std::error_code ec;
    std::vector<std::string> found;
    if (fs::is_directory(p, ec)) {
      for (auto it = fs::recursive_directory_iterator(p, fs::directory_options::follow_directory_symlink, ec);
           it != fs::recursive_directory_iterator(); it.increment(ec)) {
        if (ec) break;
        if (it->is_regular_file() && IsMotionFile(it->path().string())) found.push_back(it->path().string());
      }
      if (ec) return Unavailable(p + ": " + ec.message());
    } else if (fs::exists(p, ec)) {
      found.push_back(p);
    } else {
      return NotFound(p + ": no such file or directory");
    }
    std::sort(found.begin(), found.end());
    for (auto& f : found)
      if (seen.insert(f).second) out.push_back(std::move(f));
  }
  return out;
}

}  // namespace natmo
