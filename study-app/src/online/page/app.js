// The participant page: a small runner of Mien's own (no build step). The server's session
// runner decides every screen; this page draws it, times each trial on the browser's clock
// (interval, fixation, onset, answers, from `performance.now()`), and sends the trial whole.
// Every event waits in an outbox (localStorage) until the server says it is stored, and is
// sent again after a reload or a failed request, with back-off; the completion redirect comes
// from the server only once it holds every row.
'use strict';

const screen = document.getElementById('screen');
const linkKey = 'mien:' + location.pathname + location.search;
const outboxKey = linkKey + ':outbox';
let study = null;
let token = null;
let firstTrial = true;
let keyHandler = null;
// What happens to the page during a trial (tab switches, focus, fullscreen), from its start.
let happenings = null;
let trialStart = 0;
const happened = (kind) => { if (happenings) happenings.push({ kind, at_ms: performance.now() - trialStart }); };
document.addEventListener('visibilitychange', () => happened(document.hidden ? 'hidden' : 'visible'));
window.addEventListener('blur', () => happened('blur'));
window.addEventListener('focus', () => happened('focus'));
document.addEventListener('fullscreenchange', () => { if (!document.fullscreenElement) happened('fullscreen_exit'); });

const el = (tag, attrs = {}, ...children) => {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === 'class') node.className = v;
    else if (k.startsWith('on')) node.addEventListener(k.slice(2), v);
    else node.setAttribute(k, v);
  }
  for (const child of children) node.append(child);
  return node;
};
const paragraphs = (text) => (text || '').split('\n\n').map((p) => p.split(/\s+/).join(' ').trim())
  .filter((p) => p).map((p) => el('p', {}, p));
const fill = (text, values) => Object.entries(values).reduce((t, [k, v]) => t.split(`{${k}}`).join(String(v)), text);
const show = (...nodes) => { screen.replaceChildren(...nodes); };
const onKey = (f) => { keyHandler = f; };
document.addEventListener('keydown', (e) => { if (keyHandler) keyHandler(e); });

// Key names as the session runner knows them (`protocols::model::KEY_NAMES`, `enter`).
function keyName(e) {
  const named = { Enter: 'enter', ' ': 'space', ArrowLeft: 'left', ArrowRight: 'right', ArrowUp: 'up', ArrowDown: 'down', Escape: 'escape' };
  if (named[e.key]) return named[e.key];
  if (/^F([1-9]|1[0-2])$/.test(e.key)) return e.key.toLowerCase();
  if (/^[a-zA-Z0-9]$/.test(e.key)) return e.key.toLowerCase();
  return null;
}

async function call(method, path, body) {
  const response = await fetch(path, {
    method,
    headers: body ? { 'Content-Type': 'application/json' } : {},
    body: body ? JSON.stringify(body) : undefined,
  });
  const data = await response.json().catch(() => ({}));
  return { status: response.status, data };
}

// Sends an event until the server stores it: network failures and 5xx are retried after
// 0.5, 1, 2 … 30 s; a 409 (the page was behind) takes the server's screen.
async function send(event) {
  localStorage.setItem(outboxKey, JSON.stringify(event));
  for (let wait = 500; ; wait = Math.min(wait * 2, 30000)) {
    let result = null;
    try { result = await call('POST', `/api/sessions/${token}/events`, event); } catch (e) { result = null; }
    if (result && result.status < 500) {
      localStorage.removeItem(outboxKey);
      if (result.status === 200) return result.data;
      // The page was behind: the session's screen comes with the refusal.
      if (result.status === 409 && result.data.view) return result.data.view;
      return failed(result.data.error || `error ${result.status}`);
    }
    await new Promise((r) => setTimeout(r, wait));
  }
}

function failed(message) {
  keyHandler = null;
  show(el('p', { class: 'error' }, message));
  return null;
}

function button(label, action, hint) {
  const b = el('button', { onclick: action }, label);
  return hint ? el('div', {}, b, el('span', { class: 'hint' }, hint)) : el('div', {}, b);
}

// A screen whose only action is its button (or Enter).
function buttonScreen(nodes, label) {
  // Once: a double click or Enter twice must not skip the next screen.
  let sent = false;
  const go = async () => {
    if (sent) return;
    sent = true;
    keyHandler = null;
    draw(await send({ event: 'continue' }));
  };
  show(...nodes, button(label, go, study.texts.enter_hint));
  onKey((e) => { if (keyName(e) === 'enter') { e.preventDefault(); go(); } });
}

function draw(view) {
  if (!view) return;
  keyHandler = null;
  // For the lab's own checks and automation: which screen, which trial.
  document.body.dataset.screen = view.screen;
  document.body.dataset.index = view.index === undefined ? '' : String(view.index);
  const t = study.texts;
  switch (view.screen) {
    case 'consent': {
      buttonScreen([el('h1', {}, t.consent_title), ...paragraphs(t.consent)], t.agree);
      // The protocol's decline button, where it gives one: nothing is stored.
      if (t.decline) screen.append(button(t.decline, async () => { keyHandler = null; draw(await send({ event: 'decline' })); }));
      return undefined;
    }
    case 'instructions':
      return buttonScreen([el('h1', {}, t.instructions_title), ...paragraphs(t.instructions[view.page])],
        view.last ? t.begin : t.next);
    case 'after_practice':
      return buttonScreen(paragraphs(t.after_practice), t.continue_label);
    case 'break':
      return buttonScreen([el('h1', {}, fill(t.break_title, { done: view.done, total: view.total })),
        ...paragraphs(study.break_message)], t.continue_label);
    case 'questionnaire':
      return questionnaire(view);
    case 'trial':
      if (!loaded) {
        preload().then((ok) => { if (ok) trial(view); }).catch((e) => failed(String(e)));
        return undefined;
      }
      return trial(view);
    case 'end':
    case 'closed':
      show(...paragraphs(t.end).map((p) => el('h1', {}, p.textContent)));
      if (view.redirect) setTimeout(() => { location.href = view.redirect; }, 1500);
      return undefined;
    default:
      return failed(`unknown screen ${view.screen}`);
  }
}

function questionnaire(view) {
  const q = study.questionnaires[view.index];
  const t = study.texts;
  const entries = q.fields.map((f) => (f.kind.kind === 'choice' ? { choice: null }
    : f.kind.kind === 'multiple' ? { multiple: [] } : { text: '' }));
  const fields = q.fields.map((f, i) => {
    const id = `field-${i}`;
    const prompt = f.required ? f.prompt : `${f.prompt} ${t.optional_label}`;
    let widget;
    if (f.kind.kind === 'choice' || f.kind.kind === 'multiple') {
      const multiple = f.kind.kind === 'multiple';
      widget = el('div', { class: 'options', role: multiple ? 'group' : 'radiogroup', 'aria-labelledby': id },
        ...f.kind.options.map((o) => {
          const input = el('input', { type: multiple ? 'checkbox' : 'radio', name: id, value: o.name });
          input.addEventListener('change', () => {
            if (multiple) {
              entries[i].multiple = [...widget.querySelectorAll('input:checked')].map((x) => x.value);
            } else entries[i].choice = o.name;
          });
          return el('label', {}, input, ' ', o.label);
        }));
    } else {
      widget = el('input', { type: 'text', id: `${id}-input`, 'aria-labelledby': id });
      widget.addEventListener('input', () => { entries[i].text = widget.value; });
    }
    const problem = (view.problems || []).find(([k]) => k === i);
    return el('div', { class: 'field' }, el('label', { id, for: `${id}-input` }, prompt), widget,
      problem ? el('div', { class: 'problem' }, problem[1]) : '');
  });
  let sent = false;
  const go = async () => {
    if (sent) return;
    sent = true;
    draw(await send({ event: 'questionnaire', index: view.index, entries }));
  };
  show(el('h1', {}, q.title), ...fields, button(t.continue_label, go));
}

// Whether digits answer a question by default (`Question::takes_default_digits`).
const takesDigits = (q) => (q.kind === 'choice' ? Object.keys(q.keys).length === 0 || q.preference
  : q.kind === 'scale' ? Object.keys(q.keys).length === 0 && q.min === 1 && q.max <= 9 : false);

// The session's stimuli, loaded before the first trial it shows (as object URLs, so a trial
// never waits on the network): progress in the protocol's words, and past its budget its
// choice — say so and keep loading, or end the session (the server sends the code).
let loaded = null;
async function preload() {
  const t = study.texts;
  const budget = 1000 * study.timeline.preload_budget_s;
  const urls = (await call('GET', `/api/sessions/${token}/stimuli`)).data;
  const progress = el('p', {}, fill(t.preloading, { percent: 0 }));
  show(progress);
  const started = performance.now();
  const objects = new Map();
  let done = 0;
  const ending = study.timeline.slow_preload === 'end';
  // One file, tried again each second (a failed or missing one too) while the budget lasts
  // (when the protocol waits, for as long as it takes).
  const one = async (url) => {
    for (;;) {
      try {
        const response = await fetch(url);
        if (response.ok) {
          objects.set(url, URL.createObjectURL(await response.blob()));
          done += 1;
          progress.textContent = fill(t.preloading, { percent: Math.round((100 * done) / urls.length) });
          return true;
        }
      } catch (e) { /* the network: tried again */ }
      if (ending && performance.now() - started > budget) return false;
      await new Promise((r) => setTimeout(r, 1000));
    }
  };
  const all = Promise.all(urls.map(one)).then((results) => results.every((r) => r));
  const slow = new Promise((r) => setTimeout(() => r('slow'), budget));
  let outcome = await Promise.race([all, slow]);
  if (outcome === 'slow' && ending) outcome = false;
  if (outcome === 'slow') {
    show(el('p', {}, t.slow_preload), progress);
    outcome = await all;
  }
  if (!outcome) {
    draw(await send({ event: 'preload_failed' }));
    return false;
  }
  loaded = objects;
  return true;
}

// A clip's frame log (`requestVideoFrameCallback`): each distinct frame of its first pass,
// when the compositor presented it and when it was due, both in ms from the onset. It
// measures what the browser handed to the compositor, not the photons.
function frameLog(stimulus) {
  const seen = new Map();
  let wrapped = false;
  let last = -1;
  return {
    watch(video) {
      if (!('requestVideoFrameCallback' in video) || !stimulus.fps) return;
      this.watched = true;
      const onFrame = (now, meta) => {
        const frame = Math.round(meta.mediaTime * stimulus.fps);
        if (frame < last) wrapped = true;
        last = frame;
        if (!wrapped && !seen.has(frame) && frame < stimulus.frames) seen.set(frame, meta.presentationTime || now);
        if (!wrapped) video.requestVideoFrameCallback(onFrame);
      };
      video.requestVideoFrameCallback(onFrame);
    },
    // A side-by-side pair's other clip: its first reported frame and when it was presented
    // (a clip's frame 0 may already be up before playback starts, so the start is that time
    // less the frame's place in the clip).
    watchOther(video) {
      if (!('requestVideoFrameCallback' in video) || !stimulus.fps) return;
      video.requestVideoFrameCallback((now, meta) => {
        this.other = (meta.presentationTime || now) - 1000 * meta.mediaTime;
      });
    },
    other: null,
    watched: false,
    report(onset) {
      // Nothing measured (no requestVideoFrameCallback, no frame rate): no figures at all.
      if (!stimulus || !stimulus.clip || !this.watched) return null;
      const log = [...seen.entries()].sort((a, b) => a[0] - b[0])
        .map(([frame, at]) => [frame, at - onset, (1000 * frame) / stimulus.fps]);
      const [firstFrame, firstAt] = log.length ? [log[0][0], log[0][1] + onset] : [null, null];
      const start = firstFrame === null ? null : firstAt - (1000 * firstFrame) / stimulus.fps;
      const pair = this.other !== null && start !== null ? this.other - start : null;
      return { expected: stimulus.frames, presented: seen.size, log, pair_onset_difference_ms: pair };
    },
  };
}

// Each drawn trial's number: a trial drawn again (a stale reply) retires the earlier one's
// timers, which then send nothing.
let generation = 0;

function trial(view) {
  generation += 1;
  const mine = generation;
  const current = () => mine === generation;
  const t = study.texts;
  const timeline = study.timeline;
  const questions = study.questions;
  const answers = questions.map(() => null);
  const inputs = [];
  let onset = null;
  let ended = false;
  const side = timeline.stimulus_size.pixels ? `${timeline.stimulus_size.pixels}px` : '45vh';
  const pairSide = view.pair && view.pair.sequential_gap_s === null && view.stimuli.length > 1;
  const stage = el('div', { class: 'stage', style: `width:${pairSide ? `calc(2 * ${side})` : side};height:${side}` });
  const shownOptions = (q) => {
    const order = view.option_orders[q.id];
    return order ? order.map((n) => q.options.find((o) => o.name === n)).filter(Boolean) : q.options;
  };
  const marks = [];
  const mark = (i, value) => {
    answers[i] = value;
    for (const [q, key, b] of marks) if (q === i) b.classList.toggle('chosen', JSON.stringify(key) === JSON.stringify(value));
    done.disabled = !canContinue();
  };
  const canContinue = () => questions.every((q, i) => !q.required || answers[i] !== null);
  const since = () => performance.now() - onset;
  const answer = (i, value) => {
    if (onset === null || ended) return;
    inputs.push({ kind: 'answer', question: i, value, at_ms: since() });
    mark(i, value);
  };
  const questionNodes = questions.map((q, i) => {
    const prompt = el('div', { class: 'prompt' }, q.required ? q.prompt : `${q.prompt} ${t.optional_label}`);
    const keyOf = (k) => (k ? el('span', { class: 'key' }, `[${k}]`) : '');
    if (q.kind === 'choice') {
      const buttons = shownOptions(q).map((o, k) => {
        const key = q.keys[o.name] || (takesDigits(q) && k < 9 ? String(k + 1) : null);
        const b = el('button', { onclick: () => answer(i, { option: o.name }) }, o.label, keyOf(key));
        marks.push([i, { option: o.name }, b]);
        return b;
      });
      return el('div', { class: 'question' }, prompt, ...buttons);
    }
    if (q.kind === 'scale') {
      const points = [];
      for (let p = q.min; p <= q.max; p++) {
        const key = q.keys[p] || (takesDigits(q) ? String(p) : null);
        const b = el('button', { onclick: () => answer(i, { point: p }) }, String(p), keyOf(key));
        marks.push([i, { point: p }, b]);
        points.push(b);
      }
      return el('div', { class: 'question' }, prompt, el('div', {}, ...points),
        el('div', { class: 'scale-ends' }, el('span', {}, q.min_label), el('span', {}, q.max_label)));
    }
    const slider = el('input', { type: 'range', class: 'slider unset', min: q.min, max: q.max, step: 'any', 'aria-label': q.prompt });
    // A click where the (hidden) thumb already is changes no value, so the release answers too.
    const place = () => { slider.classList.remove('unset'); answer(i, { position: Number(slider.value) }); };
    slider.addEventListener('change', place);
    slider.addEventListener('pointerup', place);
    return el('div', { class: 'question' }, prompt, slider,
      el('div', { class: 'scale-ends' }, el('span', {}, q.min_label), el('span', {}, q.max_label)));
  });
  happenings = [];
  trialStart = performance.now();
  const log = frameLog(view.stimuli[0]);
  let sequentialStart = null;
  const finish = async (end) => {
    if (ended || !current()) return;
    ended = true;
    keyHandler = null;
    const frames = log.report(onset);
    const pageEvents = happenings;
    happenings = null;
    stage.replaceChildren();
    draw(await send({ event: 'trial', index: view.index, inputs, end, frames, page_events: pageEvents }));
  };
  const done = el('button', { onclick: () => finish({ kind: 'continue', at_ms: since() }) }, t.continue_label);
  done.disabled = true;
  const panel = el('div', { style: 'visibility:hidden' }, ...questionNodes, el('div', {}, done, el('span', { class: 'hint' }, t.enter_hint)));
  const header = [];
  if (timeline.progress === 'text') header.push(el('div', { class: 'progress' }, fill(t.progress, { k: view.number, n: view.of })));
  if (timeline.progress === 'bar') header.push(el('div', { class: 'bar' }, el('div', { style: `width:${(100 * view.number) / view.of}%` })));
  if (view.practice) header.push(el('div', { class: 'progress' }, t.practice_label));
  show(...header, stage, panel);
  document.body.dataset.phase = 'wait';

  // Keys, as the lab's session maps them (`Session::key_answer`), for what the page shows;
  // the server replays each key and decides.
  const keyAnswer = (key) => {
    const bound = [];
    questions.forEach((q, i) => {
      if (q.kind === 'choice') for (const [o, k] of Object.entries(q.keys)) if (k === key) bound.push([i, { option: o }]);
      if (q.kind === 'scale') for (const [p, k] of Object.entries(q.keys)) if (k === key) bound.push([i, { point: Number(p) }]);
    });
    if (bound.length) return bound.find(([i]) => answers[i] === null) || bound[0];
    const digit = Number(key);
    if (!(digit >= 1 && digit <= 9)) return null;
    const i = questions.findIndex((q, k) => answers[k] === null && takesDigits(q));
    if (i < 0) return null;
    const q = questions[i];
    if (q.kind === 'choice') { const o = shownOptions(q)[digit - 1]; return o ? [i, { option: o.name }] : null; }
    return digit <= q.max ? [i, { point: digit }] : null;
  };
  onKey((e) => {
    const key = keyName(e);
    if (!key || onset === null || ended) return;
    e.preventDefault();
    if (key === 'enter') { if (canContinue()) finish({ kind: 'continue', at_ms: since() }); return; }
    // Escape asks for the experimenter in the lab; online there is none.
    if (key === 'escape') return;
    const found = keyAnswer(key);
    inputs.push({ kind: 'key', key, at_ms: since() });
    if (found) mark(found[0], found[1]);
  });

  // The timeline: the interval (not before the session's first trial), the fixation, the onset.
  const source = (s) => (loaded && loaded.get(s.url)) || s.url;
  const stimuli = view.stimuli.map((s) => (s.clip
    ? el('video', { src: source(s), muted: '', playsinline: '', preload: 'auto' })
    : el('img', { src: source(s), alt: '' })));
  for (const v of stimuli) if (v.tagName === 'VIDEO') { v.muted = true; v.loop = timeline.clip === 'loop'; }
  const ready = Promise.all(stimuli.map((s) => new Promise((resolve) => {
    if (s.tagName === 'VIDEO') { if (s.readyState >= 3) resolve(); else s.addEventListener('canplaythrough', resolve, { once: true }); s.addEventListener('error', resolve, { once: true }); }
    else if (s.complete) resolve(); else { s.onload = resolve; s.onerror = resolve; }
  })));
  const wait = (s) => new Promise((r) => setTimeout(r, 1000 * s));
  (async () => {
    const started = performance.now();
    await ready;
    const interval = firstTrial ? 0 : timeline.iti_s;
    firstTrial = false;
    await wait(Math.max(0, interval - (performance.now() - started) / 1000));
    if (timeline.fixation_s > 0) {
      stage.replaceChildren(el('div', { class: 'fixation' }, '+'));
      await wait(timeline.fixation_s);
    }
    const labelled = (node, k) => (view.pair ? el('div', { class: 'member' }, node, el('span', { class: 'place' }, view.pair.labels[k])) : node);
    const play = (v) => { if (v.tagName === 'VIDEO') v.play().catch(() => {}); };
    if (view.pair && view.pair.sequential_gap_s !== null) {
      // One after the other: `a` (a clip for its length, an image for stimulus_ms), the gap,
      // then `b`, whose appearance is the trial's onset.
      const a = view.stimuli[0];
      stage.replaceChildren(labelled(stimuli[0], 0));
      await new Promise((r) => requestAnimationFrame(() => r()));
      if (stimuli[0].tagName === 'VIDEO') log.watch(stimuli[0]);
      play(stimuli[0]);
      sequentialStart = performance.now();
      await wait(a.clip && a.fps ? a.frames / a.fps : timeline.stimulus_s || 0);
      if (stimuli[0].tagName === 'VIDEO') stimuli[0].pause();
      stage.replaceChildren();
      await wait(view.pair.sequential_gap_s);
      stage.replaceChildren(labelled(stimuli[1], 1));
      await new Promise((r) => requestAnimationFrame(() => r()));
      play(stimuli[1]);
    } else {
      // One stimulus, or a pair side by side at equal size (clips started on the same frame).
      stage.classList.toggle('pair', stimuli.length > 1);
      stage.replaceChildren(...stimuli.map(labelled));
      await new Promise((r) => requestAnimationFrame(() => r()));
      stimuli.forEach(play);
    }
    onset = performance.now();
    if (sequentialStart === null && stimuli[0] && stimuli[0].tagName === 'VIDEO') log.watch(stimuli[0]);
    if (pairSide && stimuli[1].tagName === 'VIDEO') log.watchOther(stimuli[1]);
    // One after the other: the pair's onset difference is how long after a began b appeared.
    if (sequentialStart !== null) log.other = onset;
    panel.style.visibility = 'visible';
    document.body.dataset.phase = 'answer';
    if (timeline.stimulus_s !== null && !view.stimuli.some((s) => s.clip)) {
      setTimeout(() => { if (!ended && current()) stage.replaceChildren(); }, 1000 * timeline.stimulus_s);
    }
    if (timeline.timeout_s !== null) setTimeout(() => finish({ kind: 'timeout' }), 1000 * timeline.timeout_s);
  })();
}

// The display's refresh rate: the median interval of 30 animation frames.
function refreshRate() {
  return new Promise((resolve) => {
    const times = [];
    const step = (t) => {
      times.push(t);
      if (times.length < 31) requestAnimationFrame(step);
      else {
        const gaps = times.slice(1).map((x, i) => x - times[i]).sort((a, b) => a - b);
        resolve(1000 / gaps[15]);
      }
    };
    requestAnimationFrame(step);
  });
}

// What this page load runs on, for the session's record.
async function reportEnvironment() {
  const hz = await refreshRate();
  const environment = {
    user_agent: navigator.userAgent,
    platform: (navigator.userAgentData && navigator.userAgentData.platform) || navigator.platform,
    language: navigator.language,
    window: [window.innerWidth, window.innerHeight],
    screen: [window.screen.width, window.screen.height],
    pixel_ratio: window.devicePixelRatio,
    refresh_hz: Math.round(hz * 10) / 10,
    cross_origin_isolated: window.crossOriginIsolated === true,
  };
  call('POST', `/api/sessions/${token}/environment`, environment).catch(() => {});
}

async function boot() {
  study = (await call('GET', '/api/study')).data;
  document.title = study.title;
  // The protocol's fonts draw its texts first, as in the lab window, then the browser's.
  if (study.fonts > 0) {
    const faces = [...Array(study.fonts).keys()];
    document.head.append(el('style', {}, faces.map((i) => `@font-face { font-family: mien-${i}; src: url(/fonts/${i}); }`).join('\n')));
    document.body.style.fontFamily = `${faces.map((i) => `mien-${i}`).join(', ')}, system-ui, sans-serif`;
  }
  const link = Object.fromEntries(new URLSearchParams(location.search));
  token = localStorage.getItem(linkKey);
  let view = null;
  if (token) {
    const resumed = await call('GET', `/api/sessions/${token}`);
    if (resumed.status === 200) view = resumed.data;
    else if (resumed.status === 404) token = null;
    else return failed(resumed.data.error || `error ${resumed.status}`);
  }
  if (!token) {
    const started = await call('POST', '/api/sessions', { link });
    if (started.status !== 200) return failed(started.data.error || `error ${started.status}`);
    token = started.data.token;
    localStorage.setItem(linkKey, token);
    // An event left from another session never reaches this one.
    localStorage.removeItem(outboxKey);
    view = started.data;
  }
  reportEnvironment();
  const pending = localStorage.getItem(outboxKey);
  if (pending) view = await send(JSON.parse(pending));
  firstTrial = true;
  setInterval(() => { call('POST', `/api/sessions/${token}/heartbeat`).catch(() => {}); }, 30000);
  draw(view);
  return undefined;
}

boot().catch((e) => failed(String(e)));
