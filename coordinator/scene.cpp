// Scene reading: the text parsed with its locations, then resolved section by section
// (scene_sections.hpp; one file per section: scene_domain, scene_time, scene_fluid,
// scene_particles, scene_output, scene_stability).
#include "scene.hpp"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include <sys/stat.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <string_view>

#include "scene_sections.hpp"

namespace coord {

namespace gp = google::protobuf;
namespace sc = lbmdem::scene;

namespace {

// Collects text-format parse errors with their line and column.
class Collector : public gp::io::ErrorCollector {
 public:
  explicit Collector(std::string file) : file_(std::move(file)) {}
  void AddError(int line, gp::io::ColumnNumber column, const std::string& message) override {
    if (first_.empty())
      first_ = file_ + ":" + std::to_string(line + 1) + ":" + std::to_string(column + 1) + ": " + message;
  }
  void AddWarning(int, gp::io::ColumnNumber, const std::string&) override {}
  const std::string& first() const { return first_; }

 private:
  std::string file_;
  std::string first_;
};

sc::Scene parse_text(const std::string& text, const std::string& file, gp::TextFormat::ParseInfoTree* tree) {
  sc::Scene scene;
  gp::TextFormat::Parser parser;
  Collector errors(file);
  parser.RecordErrorsTo(&errors);
  parser.WriteLocationsTo(tree);
  parser.AllowUnknownField(false);
  if (!parser.ParseFromString(text, &scene))
    throw InputError(errors.first().empty() ? file + ": not a valid scene" : errors.first());
  return scene;
}

}  // namespace

ResolvedScene parse_scene(const std::string& text, const std::string& file_label) {
  gp::TextFormat::ParseInfoTree tree;
  ResolvedScene r;
  r.file = file_label;
  // A UTF-8 byte-order mark (editors on Windows write one) is no part of the text format.
  constexpr std::string_view kBom = "\xEF\xBB\xBF";
  r.text = std::string_view(text).substr(0, kBom.size()) == kBom ? text.substr(kBom.size()) : text;
  r.scene = parse_text(r.text, file_label, &tree);
  const sc::Scene& s = r.scene;
  const Where root(&r.file, &tree, sc::Scene::descriptor(), "", 1);
  r.name = s.name().empty() ? file_label : s.name();

  resolve_domain(root, r);
  resolve_geometry(root, r);
  resolve_time_settings(root, r);
  r.has_fluid = s.has_fluid();
  if (r.has_fluid)
    resolve_fluid(root, r);  // sets the coupling step dt; obstacles need the lattice
  else
    resolve_step_without_fluid(root, r);
  resolve_run_length(root, r);
  resolve_particles(root, r);
  resolve_output(root, r);
  resolve_stability(root, r);
  // Across the sections, once every limit is known.
  refuse_unstable_start(root, r);
  resolve_duct_error_plane(root, r);
  if (!r.has_fluid && !r.has_particles)
    root.fail_here("the scene has neither a fluid nor particles: nothing to simulate");
  return r;
}

ResolvedScene load_scene_file(const std::string& path) {
  // A scene is a short text file: a directory, a device (/dev/zero never ends) or a file of
  // gigabytes is refused before it is read. Pipes (bash's <(...)) are read up to the limit.
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) throw InputError(path + ": cannot open the scene file: " + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) throw InputError(path + ": is a directory, not a scene file");
  if (!S_ISREG(st.st_mode) && !S_ISFIFO(st.st_mode))
    throw InputError(path + ": is not a regular file (a device or a socket); give a scene file");
  const auto too_large = [&] {
    return InputError(path + ": is larger than " + std::to_string(kLargestSceneFile >> 20) +
                      " MiB; a scene is a short text file (list many particles in a generated scene of less)");
  };
  if (S_ISREG(st.st_mode) && st.st_size > kLargestSceneFile) throw too_large();
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open the scene file");
  std::string text;
  char chunk[65536];
  while (in.read(chunk, sizeof chunk) || in.gcount() > 0) {
    text.append(chunk, std::size_t(in.gcount()));
    if (text.size() > std::size_t(kLargestSceneFile)) throw too_large();  // it grew, or a pipe
  }
  if (in.bad()) throw InputError(path + ": cannot read the scene file");
  return parse_scene(text, path);
}

}  // namespace coord
