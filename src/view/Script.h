#pragma once
/// @file Script.h
/// Scripted viewer runs (tests, demos): a JSON list of actions done in order at frame
/// boundaries (the action names are listed in Viewer.h). The player only parses and sequences;
/// what an action does is the ScriptTarget's.

#include "render/Camera.h"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <string>
#include <vector>

namespace volcast::view {

/// What a script can ask of the viewer.
class ScriptTarget {
public:
    virtual ~ScriptTarget() = default;
    virtual void setCamera(const Camera& camera) = 0;
    virtual void orbitBy(double dAzimuthDeg, double dElevationDeg) = 0;
    virtual void loadTransferFunction(const std::filesystem::path& file) = 0;
    /// The image size: the window is the image plus the panel while the panel shows.
    virtual void resizeImage(int width, int height) = 0;
    virtual void iconify() = 0;
    virtual void restore() = 0;
    virtual void screenshot(const std::filesystem::path& file) = 0;
    virtual void windowShot(const std::filesystem::path& file) = 0;
    /// Preview levels coarser while moving; -1: the viewer's own choice.
    virtual void forcePreview(int levels) = 0;
    virtual void showPanel(bool show) = 0;
    virtual void saveTransferFunction(const std::filesystem::path& file) = 0;
    virtual void saveCamera(const std::filesystem::path& file) = 0;
    virtual void quit() = 0;
};

class ScriptPlayer {
public:
    ScriptPlayer() = default;  ///< no script: finished from the start
    /// Reads @p file; throws Error(Usage) naming it unless it is {"actions": [...]}.
    explicit ScriptPlayer(const std::filesystem::path& file);

    /// At a frame boundary: does the next actions until one waits ({"frames": n} waits n
    /// frames, {"waitConverged": true} until @p converged, and a window shot for the frame it
    /// is taken from). A failing action throws Error(Usage) naming the file and the action.
    void advance(ScriptTarget& target, bool converged);
    bool finished() const { return mNext == mActions.size(); }

private:
    /// Does one action; returns false when later actions must wait for the next frame.
    bool perform(const nlohmann::json& action, ScriptTarget& target);

    std::filesystem::path mFile;
    std::vector<nlohmann::json> mActions;
    size_t mNext = 0;
    int mWaitFrames = 0;
    bool mWaitConverged = false;
};

}  // namespace volcast::view
