// ama-pin additions to the meshcat page (offline file and live viewer alike):
// 1. the animation's time slider works from the first click (meshcat 0.3.2 only applies a seek
//    to actions that have been played once; schedule them on the first seek);
// 2. a heads-up line: time, step, the branch the arm is on (the visible branch halo), the
//    reference's branch, β and γ (read from the scene nodes ama/hud/sample = (k, t, 0) and
//    ama/hud/singular = (β, γ, 0), which the animation or the live stream moves).
(function () {
    const animator = viewer.animator;
    const seek = animator.seek.bind(animator);
    animator.seek = function (time) {
        for (const action of this.actions) {
            if (!action.isScheduled()) { action.play(); }
        }
        seek(time);
    };
    const hud = document.createElement("div");
    hud.id = "ama-hud";
    hud.style.cssText = "position:absolute;left:8px;bottom:8px;padding:4px 8px;" +
        "font:13px/1.3 monospace;color:#fff;background:rgba(0,0,0,0.55);border-radius:4px;" +
        "pointer-events:none;white-space:pre";
    document.body.appendChild(hud);
    const find = (path) => {
        let node = viewer.scene_tree;
        for (const name of path) {
            node = node.children[name];
            if (node === undefined) { return null; }
        }
        return node;
    };
    function update() {
        const sample = find(["meshcat", "ama", "hud", "sample"]);
        const singular = find(["meshcat", "ama", "hud", "singular"]);
        const halos = find(["meshcat", "ama", "arm_base", "branch_now"]);
        const base = find(["meshcat", "ama", "arm_base"]);
        if (sample && singular && halos && base) {
            const k = Math.round(sample.object.position.x), t = sample.object.position.y;
            const beta = singular.object.position.x, gamma = singular.object.position.y;
            let branch = "?";
            for (const [name, node] of Object.entries(halos.children)) {
                if (node.object.visible) { branch = name; }
            }
            const ref = Object.keys(base.children).find((n) => n.startsWith("reference_"));
            const reference = ref ? ref.slice("reference_".length) : "?";
            window.amaHud = {k: k, t_s: t, beta_m: beta, gamma_m: gamma, branch: branch,
                             reference_branch: reference};
            hud.textContent = `t = ${t.toFixed(2)} s · step ${k} · branch ${branch}` +
                ` (reference ${reference}) · β = ${beta.toFixed(3)} m · γ = ${gamma.toFixed(3)} m`;
        }
        requestAnimationFrame(update);
    }
    requestAnimationFrame(update);
})();
