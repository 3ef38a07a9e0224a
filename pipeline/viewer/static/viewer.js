// The dataset viewer's page: asks the /api endpoints of pipeline.viewer.app and draws the grid.
"use strict";

const PAGE_SIZE = 12;
const LIVE_INTERVAL_MS = 2000;
const FILTERS = ["primitive", "policy", "round", "object_set", "reward_min", "reward_max",
  "label_min", "label_max", "episode_index"];
const state = { offset: 0, summary: null, rows: -1, timer: null };

const $ = (id) => document.getElementById(id);

async function getJSON(url, options) {
  const response = await fetch(url, options);
  const body = await response.json();
  if (!response.ok) throw new Error(body.detail || response.statusText);
  return body;
}

function query() {
  const params = new URLSearchParams({ view: $("view").value, offset: state.offset,
    limit: PAGE_SIZE });
  for (const name of FILTERS) {
    const value = $("f-" + name).value;
    if (value !== "") params.set(name, value);
  }
  return params;
}

function fillChoices(summary) {
  for (const [name, values] of Object.entries(summary.choices)) {
    const select = $("f-" + name);
    const current = select.value;
    select.replaceChildren(new Option("all", ""));
    for (const value of values) select.add(new Option(String(value), String(value)));
    select.value = values.map(String).includes(current) ? current : "";
  }
  $("label-filter").hidden = summary.labels.length === 0;
  $("dataset").textContent = `${summary.dataset} · ${summary.files.length} file(s) · ` +
    `${summary.rows} actions` + (summary.model ? ` · model ${summary.model.model_id}` : "");
}

function image(src, title) {
  const img = document.createElement("img");
  img.src = src;
  img.title = title;
  img.alt = title;
  img.className = title.split(" ")[0];
  img.loading = "lazy";
  return img;
}

function number(value, digits = 3) {
  return value === null || value === undefined ? "–" : Number(value).toFixed(digits);
}

function excludeButton(episode, excluded) {
  const button = document.createElement("button");
  button.className = "exclude";
  button.textContent = excluded ? "include episode again" : "exclude episode";
  button.onclick = async () => {
    try {
      if (excluded) {
        await getJSON(`/api/exclusions/${episode}`, { method: "DELETE" });
      } else {
        await getJSON("/api/exclusions", { method: "POST",
          headers: { "Content-Type": "application/json" },
          body: JSON.stringify({ episode_index: episode, reason: "marked in the viewer" }) });
      }
      await refresh();
    } catch (error) { $("error").textContent = error.message; }
  };
  return button;
}

function actionCard(row) {
  const card = document.createElement("article");
  card.className = "card " + (row.grasp_success ? "success" : "failure") +
    (row.excluded ? " excluded" : "");
  card.dataset.index = row.index;
  card.dataset.episode = row.episode_index;
  const images = document.createElement("div");
  images.className = "images";
  const base = `/api/rows/${row.index}`;
  images.append(image(`${base}/depth_before.png?overlay=true`, "before (depth, executed action)"));
  images.append(image(`${base}/depth_after.png?overlay=true`, "after (depth)"));
  if (state.summary.model) images.append(image(`${base}/heatmap.png`, "heatmap of the model"));
  if (row.object_pixel_size_m !== null) {
    images.append(image(`${base}/object_color.png`, "object image (semantic grasping)"));
  }
  if (row.grasp_index !== null) {  // a place row: its goal image, where it had one
    const goal = image(`${base}/goal_depth.png`, "goal image (depth)");
    goal.onerror = () => goal.remove();
    images.append(goal);
  }
  card.append(images);
  const pose = row.executed_pose_x === null ? "commanded" : "executed";
  const p = pose === "executed" ? "executed_pose_" : "pose_";
  const labels = state.summary.labels.map((l) => `${l.kind} ${number(row[l.column])}`).join(", ");
  const meta = document.createElement("div");
  meta.className = "meta";
  meta.innerHTML = `<b>#${row.index}</b> episode ${row.episode_index} frame ${row.frame_index}` +
    ` · round ${row.round} · ${row.policy} · ${row.object_set}<br>` +
    `<b>${row.primitive}</b> ${pose} x ${number(row[p + "x"])} y ${number(row[p + "y"])}` +
    ` z ${number(row[p + "z"])} m, a ${number(row[p + "a"], 2)} rad, jaws ` +
    `${number(1000 * row.gripper_width_m, 0)} → ${number(1000 * row.final_gripper_width_m, 0)} mm<br>` +
    `reward <b class="reward">${number(row.reward, 2)}</b>` +
    (row.estimated_reward === null ? "" : ` (estimated ${number(row.estimated_reward, 2)})`) +
    (labels ? ` · labels: <span class="labels">${labels}</span>` : "") +
    (row.flags.length ? ` · flags: ${row.flags.join(", ")}` : "") +
    (row.excluded ? " · <b>excluded</b>" : "");
  card.append(meta, excludeButton(row.episode_index, row.excluded));
  return card;
}

function episodeCard(row) {
  const card = document.createElement("article");
  card.className = "card episode" + (row.excluded ? " excluded" : "");
  card.dataset.episode = row.episode_index;
  const images = document.createElement("div");
  images.className = "images";
  images.append(image(`/api/rows/${row.first_index}/depth_before.png?overlay=true`, "first action"));
  images.append(image(`/api/rows/${row.last_index}/depth_after.png`, "after the last action"));
  const meta = document.createElement("div");
  meta.className = "meta";
  meta.innerHTML = `<b>episode ${row.episode_index}</b> · ${row.source_file} · round ${row.round}` +
    ` · ${row.policy} · ${row.object_set}<br>${row.actions} actions, ${row.successes} successful` +
    (row.excluded ? " · <b>excluded</b>" : "");
  const show = document.createElement("button");
  show.textContent = "show its actions";
  show.onclick = () => {
    $("view").value = "actions";
    $("f-episode_index").value = row.episode_index;
    state.offset = 0;
    loadGrid();
  };
  card.append(images, meta, show, excludeButton(row.episode_index, row.excluded));
  return card;
}

async function loadGrid() {
  $("error").textContent = "";
  try {
    const page = await getJSON("/api/actions?" + query());
    const cards = page.rows.map($("view").value === "episodes" ? episodeCard : actionCard);
    $("grid").replaceChildren(...cards);
    const pages = Math.max(1, Math.ceil(page.total / PAGE_SIZE));
    $("page").textContent = `page ${Math.floor(state.offset / PAGE_SIZE) + 1} of ${pages}`;
    $("total").textContent = `${page.total} ${$("view").value} match`;
    $("total").dataset.total = page.total;
    $("prev").disabled = state.offset === 0;
    $("next").disabled = state.offset + PAGE_SIZE >= page.total;
  } catch (error) { $("error").textContent = error.message; }
}

function percent(rate) { return rate === null ? "–" : (100 * rate).toFixed(1) + " %"; }

async function loadStatistics() {
  const stats = await getJSON("/api/statistics");
  const rows = [["rows", stats.rows], ["episodes", stats.episodes],
    ["excluded episodes", stats.excluded_episodes], ["success rate", percent(stats.success_rate)],
    ["collision rate", percent(stats.collision_rate)]].map(([k, v]) => `<tr><td>${k}</td><td>${v}</td></tr>`);
  for (const [title, key] of [["primitive", "primitives"], ["round", "rounds"], ["object set", "object_sets"]]) {
    rows.push(`<tr><th>per ${title}</th><th>actions</th><th>success</th><th>collision</th></tr>`);
    for (const [value, r] of Object.entries(stats[key])) {
      rows.push(`<tr><td>${value}</td><td>${r.rows}</td><td>${percent(r.success_rate)}</td>` +
        `<td>${percent(r.collision_rate)}</td></tr>`);
    }
  }
  $("stats").innerHTML = rows.join("");
  $("grasp-rate").src = "/api/plots/grasp_rate.png?t=" + Date.now();
}

async function refresh() {
  state.summary = await getJSON("/api/summary");
  state.rows = state.summary.rows;
  fillChoices(state.summary);
  await Promise.all([loadGrid(), loadStatistics()]);
}

async function poll() {
  try {
    const summary = await getJSON("/api/summary");
    if (summary.rows !== state.rows) await refresh();
  } catch (error) { $("error").textContent = error.message; }
}

function setLive(on) {
  clearInterval(state.timer);
  state.timer = on ? setInterval(poll, LIVE_INTERVAL_MS) : null;
}

for (const element of document.querySelectorAll(".filter, #view")) {
  element.addEventListener("change", () => { state.offset = 0; loadGrid(); });
}
$("clear").onclick = () => {
  for (const name of FILTERS) $("f-" + name).value = "";
  state.offset = 0;
  loadGrid();
};
$("prev").onclick = () => { state.offset = Math.max(0, state.offset - PAGE_SIZE); loadGrid(); };
$("next").onclick = () => { state.offset += PAGE_SIZE; loadGrid(); };
$("live").onchange = (event) => setLive(event.target.checked);
refresh().catch((error) => { $("error").textContent = error.message; });
