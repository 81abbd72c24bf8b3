// Types of fairwalk.js, the FairWalk browser client library (protocol v1). The messages'
// full contract is the JSON Schema in docs/schema/ (served at /v1/protocol/...).

export const PROTOCOL: 1;

/** Poses a second at most that FairWalkClient.pose sends (the rest it drops). */
export const MAX_POSE_HZ: 120;

/** JSON over fetch against the service; throws an Error with the problem's detail.
 * ``key``: an API key (sent as Authorization: Bearer) where the service has keys. */
export function api<T = unknown>(method: string, path: string, body?: unknown, key?: string): Promise<T>;

export interface Pose2D { x: number; y: number; heading: number }
export interface Avatar { position: [number, number, number]; orientation: [number, number, number, number] }
export interface HandPose extends Avatar { side: "left" | "right" }

export interface WorldPlayer {
  player_id: string;
  name: string;
  connected: boolean;
  phase: "idle" | "walking" | "resetting";
  seq: number;
  virtual: Pose2D;
  head: Avatar | null;
  hands: HandPose[] | null;
}

export interface Props { version: number; values: Record<string, unknown> }

export interface Welcome {
  type: "welcome";
  protocol: number;
  room_id: string;
  player_id: string;
  reconnect_token: string;
  space: { id: string; name: string; boundary: [number, number][]; obstacles: [number, number][][] };
  params: Record<string, number | string>;
  method: string;
  target_mode: "client" | "random";
  server_time: number;
  players: { player_id: string; name: string; connected: boolean }[];
  reset_open: number | null;
  segment: number;
  world: WorldPlayer[];
  props: Props;
}

export interface Gains { type: "gains"; segment: number; curvature: number; translation: number; rotation: number }
export interface Reset {
  type: "reset";
  reset_id: number;
  heading: number;
  /** The virtual heading to walk off with after the resume (facing the target). */
  virtual_heading: number;
  position: { x: number; y: number };
  cause: { player_id: string; reason: "boundary" };
  server_time: number;
}
export interface Resume { type: "resume"; reset_id: number; server_time: number; missing: string[]; missed: boolean; virtual_heading?: number | null }
export interface Target { type: "target"; x: number; y: number }
export interface World { type: "world"; server_time: number; players: WorldPlayer[] }
export interface GameEvent { type: "event"; name: string; data: unknown; sender: string; server_time: number }
export interface PropsMessage { type: "props"; version: number; values: Record<string, unknown>; changed: Record<string, unknown>; by: string | null }
export interface ErrorMessage { type: "error"; code: string; message: string }
export interface Closed { type: "closed"; code: number }

export interface Messages {
  welcome: Welcome;
  gains: Gains;
  reset: Reset;
  resume: Resume;
  target: Target;
  world: World;
  event: GameEvent;
  props: PropsMessage;
  error: ErrorMessage;
  closed: Closed;
  pong: { type: "pong"; t: number; server_time: number };
  player_joined: { type: "player_joined"; player_id: string; name: string };
  player_left: { type: "player_left"; player_id: string; reason: string };
}

export class FairWalkClient {
  /** ``key``: an API key for the seat request, where the service has keys. */
  constructor(options?: { key?: string });
  seq: number;
  rtt: number;
  /** server_time - local time, from ping/pong. */
  clockOffset: number;
  ws: WebSocket | null;
  welcome: Welcome | null;
  props: Props;
  world: WorldView;
  on<K extends keyof Messages>(type: K, fn: (msg: Messages[K]) => void): this;
  /** Reserve a seat (where the page may) and connect. */
  join(roomId: string, name: string, spaceId: string): Promise<Welcome>;
  /** Connect with what the game's backend handed over: a seat or reconnect token. */
  connect(url: string, credentials: { seat_token: string } | { reconnect_token: string }): Promise<Welcome>;
  send(msg: { type: string; [field: string]: unknown }): void;
  /** Sends a pose unless one went out less than 1 / MAX_POSE_HZ s ago; says whether it did. */
  pose(physical: Pose2D, virtual: Pose2D, head?: Avatar, hands?: HandPose[]): boolean;
  event(name: string, data?: unknown, to?: string): void;
  setProps(props: Record<string, unknown>, expect?: number): void;
  /** The other players now, interpolated between world snapshots. */
  others(): WorldPlayer[];
  close(): void;
}

export class WorldView {
  static DELAY: number;
  add(serverTime: number, entries: WorldPlayer[]): void;
  at(serverTime: number): WorldPlayer[];
}

/** A player's physical and virtual pose under redirection (curvature and translation gain). */
export class Body {
  constructor(px: number, py: number, heading: number);
  px: number; py: number; ph: number; vx: number; vy: number; vh: number;
  walk(distance: number, curvature: number, gain: number): void;
  /** Turn physically by `angle`; the virtual view turns `rotation` (virtual / physical) times as far. */
  turn(angle: number, rotation?: number): void;
  physical(): Pose2D;
  virtual(): Pose2D;
}

/** a - b, wrapped to [-pi, pi]. */
export function angleDiff(a: number, b: number): number;
